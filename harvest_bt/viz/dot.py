"""The tree as a Graphviz graph, optionally coloured by node status, and its rendering to SVG/PNG.

Node ``k`` in pre-order gets the DOT/SVG id ``n<k>`` (the same id :func:`~harvest_bt.viz.recorder.
tree_structure` gives it), so the HTML replay can colour an SVG rendered once by id. Shapes follow
the usual behaviour-tree drawing (→ sequence, ? selector, ⇉ parallel, hexagon decorator, rounded
leaf); a subtree expansion is drawn inside a dashed cluster named after the subtree.
"""

from __future__ import annotations

import shutil
import subprocess

import py_trees
from py_trees.behaviour import Behaviour
from py_trees.common import Status

from .paths import display_params, node_kind, node_subtree, param_summary, type_and_flags, walk

STATUS_FILL = {
    Status.SUCCESS: "#9be39b",
    Status.FAILURE: "#f4a3a3",
    Status.RUNNING: "#9cc3f5",
    Status.INVALID: "#e0e0e0",
}

MAX_LABEL_PARAMS = 3


class GraphvizMissing(RuntimeError):
    """The Graphviz ``dot`` executable is not installed."""


def _quote(text: str) -> str:
    """A DOT double-quoted string: backslashes and quotes escaped, newlines as DOT line breaks."""
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def _symbol(node: Behaviour) -> str:
    """The conventional glyph of a composite's kind, or '' for other nodes."""
    if isinstance(node, py_trees.composites.Sequence):
        return "→ "
    if isinstance(node, py_trees.composites.Selector):
        return "? "
    if isinstance(node, py_trees.composites.Parallel):
        return "⇉ "
    return ""


def _label(node: Behaviour) -> str:
    """Name (with glyph), then type and flags, then up to three key parameters, one per line.

    A subtree node's tree is named by the dashed cluster around its expansion.
    """
    lines = [_symbol(node) + node.name]
    second = type_and_flags(node)
    if second:
        lines.append(" · ".join(second))
    params = dict(list(display_params(node).items())[:MAX_LABEL_PARAMS])
    if params:
        lines.append(param_summary(params, limit=20))
    return "\n".join(lines)


def _attributes(node: Behaviour, index: int, path: str, status: Status | None) -> str:
    """The DOT attribute list of one node."""
    kind = node_kind(node)
    shape, style = {"composite": ("box", "filled,bold"), "decorator": ("hexagon", "filled"),
                    "leaf": ("box", "rounded,filled")}[kind]
    if node_subtree(node) is not None:
        style += ",dashed"
    fill = STATUS_FILL[status if status is not None else Status.INVALID]
    return (f'id="n{index}", label={_quote(_label(node))}, tooltip={_quote(path)}, '
            f'shape={shape}, style="{style}", fillcolor="{fill}"')


def to_dot(root: Behaviour, statuses: dict[str, Status | str] | None = None, title: str | None = None) -> str:
    """DOT source of the tree under ``root``; ``statuses`` (path → status) sets the fill colours."""
    numbered = list(walk(root))
    index = {id(node): k for k, (_, node) in enumerate(numbered)}
    paths = {id(node): path for path, node in numbered}
    out = ["digraph behaviour_tree {",
           '  graph [rankdir=TB, ordering=out, fontname="Helvetica", nodesep=0.25, ranksep=0.4];',
           '  node [fontname="Helvetica", fontsize=11, margin="0.12,0.05"];',
           '  edge [arrowsize=0.6, color="#555555"];']
    if title:
        out.append(f"  label={_quote(title)}; labelloc=t; fontsize=14;")

    def declare(node: Behaviour, indent: str) -> None:
        status = None
        if statuses is not None:
            status = Status(statuses.get(paths[id(node)], Status.INVALID))
        subtree = node_subtree(node)
        if subtree is not None:
            out.append(f"{indent}subgraph cluster_n{index[id(node)]} {{")
            out.append(f'{indent}  label={_quote(f"subtree {subtree!r}")}; style=dashed; color="#777777";')
            indent += "  "
        out.append(f"{indent}n{index[id(node)]} [{_attributes(node, index[id(node)], paths[id(node)], status)}];")
        for child in node.children:
            declare(child, indent)
        if subtree is not None:
            out.append(indent[:-2] + "}")

    declare(root, "  ")
    for _, node in numbered:
        for child in node.children:
            out.append(f"  n{index[id(node)]} -> n{index[id(child)]};")
    out.append("}")
    return "\n".join(out) + "\n"


def render(dot_source: str, fmt: str) -> bytes:
    """Render DOT source to ``svg`` or ``png`` bytes with the Graphviz ``dot`` executable."""
    if fmt not in ("svg", "png"):
        raise ValueError(f"unsupported format {fmt!r}: use 'svg' or 'png'")
    exe = shutil.which("dot")
    if exe is None:
        raise GraphvizMissing("Graphviz 'dot' was not found on PATH: install graphviz (apt-get install graphviz)")
    result = subprocess.run([exe, f"-T{fmt}"], input=dot_source.encode("utf-8"), capture_output=True, check=False)
    if result.returncode != 0:
        raise RuntimeError(f"dot -T{fmt} failed: {result.stderr.decode('utf-8', 'replace').strip()}")
    return result.stdout
