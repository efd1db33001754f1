"""Naming and describing tree nodes: path, type, kind, parameters, flags.

Every view of a tree (text, DOT, dumps, exports) identifies a node by its *path* and describes it by
its type, kind and parameters. Nodes built by the YAML loader carry all of this in ``node.hbt``
(:class:`harvest_bt.tree.spec.NodeMeta`); plain py_trees nodes do not, so it is derived here from the
class and the chain of names, with the loader's rule for equal sibling names (``Detect``,
``Detect#2``, ...). All views import from this one module so they agree on names and numbering.
"""

from __future__ import annotations

import enum
import json
from collections.abc import Iterator
from typing import Any, Literal

import py_trees
from py_trees.behaviour import Behaviour

from harvest_bt.tree.spec import ParamInfo

Kind = Literal["leaf", "decorator", "composite"]

# Constructor arguments of py_trees' own decorators, shown as parameters of nodes built without
# the loader (the loader records them in ``hbt.params``).
_DECORATOR_ARGS: dict[type, tuple[str, ...]] = {
    py_trees.decorators.Retry: ("num_failures",),
    py_trees.decorators.Repeat: ("num_success",),
    py_trees.decorators.Timeout: ("duration",),
    py_trees.decorators.OneShot: ("policy",),
}


def node_type(node: Behaviour) -> str:
    """The node's type name: ``hbt.type_name`` when the loader built it, else its class name."""
    meta = getattr(node, "hbt", None)
    return meta.type_name if meta is not None else type(node).__name__


def node_kind(node: Behaviour) -> Kind:
    """``composite``, ``decorator`` or ``leaf``, from the py_trees class."""
    if isinstance(node, py_trees.decorators.Decorator):
        return "decorator"
    if isinstance(node, py_trees.composites.Composite):
        return "composite"
    return "leaf"


def node_subtree(node: Behaviour) -> str | None:
    """The referenced tree's name if ``node`` is a subtree node (``hbt.subtree``), else None."""
    meta = getattr(node, "hbt", None)
    return meta.subtree if meta is not None else None


def _segment(node: Behaviour) -> str:
    """The node's own path component: its name, ``#k``-suffixed for the k-th equal sibling name."""
    parent = node.parent
    if parent is None:
        return node.name
    rank = 0
    for sibling in parent.children:
        if sibling.name == node.name:
            rank += 1
        if sibling is node:
            break
    return node.name if rank <= 1 else f"{node.name}#{rank}"


def node_path(node: Behaviour) -> str:
    """The node's path: ``hbt.path`` when present, else ``/``-joined names from the root."""
    meta = getattr(node, "hbt", None)
    if meta is not None:
        return meta.path
    if node.parent is None:
        return _segment(node)
    return f"{node_path(node.parent)}/{_segment(node)}"


def walk(root: Behaviour) -> Iterator[tuple[str, Behaviour]]:
    """Yield ``(path, node)`` for every node under ``root``, pre-order (the ``n<k>`` numbering)."""

    def visit(node: Behaviour, path: str) -> Iterator[tuple[str, Behaviour]]:
        yield path, node
        for child in node.children:
            meta = getattr(child, "hbt", None)
            yield from visit(child, meta.path if meta is not None else f"{path}/{_segment(child)}")

    yield from visit(root, node_path(root))


def node_params(node: Behaviour) -> dict[str, Any]:
    """The node's parameters: ``hbt.params``, else a leaf's ``params`` dict or a decorator's arguments."""
    meta = getattr(node, "hbt", None)
    if meta is not None:
        return dict(meta.params)
    params = getattr(node, "params", None)
    if isinstance(params, dict):
        return dict(params)
    names = next((args for cls, args in _DECORATOR_ARGS.items() if isinstance(node, cls)), ())
    return {name: getattr(node, name) for name in names if hasattr(node, name)}


def node_flags(node: Behaviour) -> dict[str, Any]:
    """How a composite behaves, read from the instance: memory of sequences/selectors, parallel policy."""
    if isinstance(node, (py_trees.composites.Sequence, py_trees.composites.Selector)):
        return {"memory": node.memory}
    if isinstance(node, py_trees.composites.Parallel):
        flags: dict[str, Any] = {"policy": type(node.policy).__name__}
        if getattr(node.policy, "synchronise", False):
            flags["synchronise"] = True
        return flags
    return {}


def type_and_flags(node: Behaviour) -> list[str]:
    """The type (when it differs from the name) and the flags as ``key=value``, for one-line views."""
    kind = node_type(node)
    items = [] if kind == node.name else [kind]
    return items + [f"{key}={param_text(value)}" for key, value in node_flags(node).items()]


def declared_params(node: Behaviour) -> dict[str, ParamInfo]:
    """The parameters the node's type declares: the class's ``PARAMS``, else those of the spec the
    loader built it from (``hbt.spec``)."""
    declared = getattr(type(node), "PARAMS", None)
    if declared is None:
        spec = getattr(getattr(node, "hbt", None), "spec", None)
        declared = spec.params_spec if spec is not None else {}
    return declared


def display_params(node: Behaviour) -> dict[str, Any]:
    """Parameters worth showing: set (not None), differing from the declared default, not a flag.

    A subtree node's ``tree`` is left out: the views name the referenced tree on their own.
    """
    declared = declared_params(node)
    hidden = set(node_flags(node)) | ({"tree"} if node_subtree(node) is not None else set())
    shown = {}
    for key, value in node_params(node).items():
        if key in hidden or value is None:
            continue
        info = declared.get(key)
        if info is not None and info.default_value is not None and _equal(value, info.default_value):
            continue
        shown[key] = value
    return shown


def _equal(a: Any, b: Any) -> bool:
    """``a == b`` as a plain bool, False where the comparison is ambiguous (arrays) or fails."""
    try:
        return bool(a == b)
    except Exception:  # noqa: BLE001 - e.g. numpy's ambiguous truth value
        return False


def param_text(value: Any) -> str:
    """A parameter value as text, as YAML and BT.CPP write it: ``true``/``false``, JSON for containers."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, enum.Enum):
        return value.name
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value, default=str, separators=(",", ":"))
    return str(value)


def param_summary(params: dict[str, Any], limit: int = 32) -> str:
    """``k=v k=v`` with each value cut to ``limit`` characters, for labels and one-line views."""
    parts = []
    for key, value in params.items():
        text = param_text(value)
        if len(text) > limit:
            text = text[: limit - 1] + "…"
        parts.append(f"{key}={text}")
    return " ".join(parts)
