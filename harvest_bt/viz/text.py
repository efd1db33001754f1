"""The tree as indented text, for terminals, logs and error messages.

One node per line: name, type (when it differs from the name), composite flags, the parameters that
differ from their defaults, the subtree a subtree node expands, and optionally a status marker, so a
printed tree says what will run without opening the YAML. The output is deterministic (it depends
only on the tree and the statuses), which lets tests compare it verbatim.
"""

from __future__ import annotations

from py_trees.behaviour import Behaviour
from py_trees.common import Status

from .paths import display_params, node_subtree, param_summary, type_and_flags, walk

STATUS_MARKERS = {
    Status.SUCCESS: "[✓]",
    Status.FAILURE: "[✕]",
    Status.RUNNING: "[*]",
    Status.INVALID: "[-]",
}


def describe(node: Behaviour) -> str:
    """One-line description: ``name (Type, flag=v) k=v ⇢ subtree 'name'``."""
    inside = type_and_flags(node)
    text = node.name + (f" ({', '.join(inside)})" if inside else "")
    params = param_summary(display_params(node))
    if params:
        text += f" {params}"
    subtree = node_subtree(node)
    if subtree is not None:
        text += f" ⇢ subtree '{subtree}'"
    return text


def ascii_tree(root: Behaviour, statuses: dict[str, Status | str] | None = None) -> str:
    """The tree under ``root`` as indented lines; ``statuses`` (path → status) adds a marker per node.

    A node missing from ``statuses`` is marked INVALID. Status names (``"RUNNING"``) are accepted as
    well as :class:`Status` values, so a recorded tick can be printed directly.
    """
    paths = {id(node): path for path, node in walk(root)}
    lines: list[str] = []

    def visit(node: Behaviour, lead: str, branch: str, child_lead: str) -> None:
        marker = ""
        if statuses is not None:
            marker = STATUS_MARKERS[Status(statuses.get(paths[id(node)], Status.INVALID))] + " "
        lines.append(f"{lead}{branch}{marker}{describe(node)}")
        for index, child in enumerate(node.children):
            last = index == len(node.children) - 1
            visit(child, child_lead, "└─ " if last else "├─ ", child_lead + ("   " if last else "│  "))

    visit(root, "", "", "")
    return "\n".join(lines) + "\n"
