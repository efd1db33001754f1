"""Planning a tree: the tree as :meth:`~harvest_bt.tree.loader.TreeLibrary.build` would make it, as data.

The planner validates every node (types, parameters against their ParamInfo, child counts, ``$name``
references, Subtree references with their overrides, cycles) and records one
:class:`~harvest_bt.tree.errors.TreeError` per fault; the loader plans every tree at load time
without instantiating anything, and again with the caller's overrides at build time.
"""

from __future__ import annotations

import copy
import typing
from dataclasses import dataclass
from typing import Any


from .errors import TreeError, did_you_mean
from .located_yaml import LocatedDict, LocatedList, Mark, to_plain
from .registry import SUBTREE, SUBTREE_PARAMS, NodeKind, NodeSpec, Registry
from .sources import REF, RESERVED, TreeDef
from .spec import NodeMeta, ParamInfo
from .values import check_value, describe

#: the deepest a tree may nest, in nodes from its root, Subtrees expanded (the harvest tree: 14)
MAX_TREE_DEPTH = 64


@dataclass
class Plan:
    """One node to build: its name, metadata, type (None for a Subtree node) and children."""

    name: str
    meta: NodeMeta
    spec: NodeSpec | None
    children: list[Plan]


@dataclass(frozen=True)
class _Frame:
    """A tree being expanded, and the Subtree node (mark, path) that entered it (None at the top)."""

    tree: TreeDef
    via: tuple[Mark, str] | None


@dataclass(frozen=True)
class _Scope:
    """Where ``$name`` resolves: Subtree overrides (innermost first), then the current tree's file."""

    frames: tuple[_Frame, ...]
    overrides: tuple[dict[str, Any], ...]

    def lookup(self, name: str) -> tuple[bool, Any]:
        for layer in (*self.overrides, self.frames[-1].tree.scope):
            if name in layer:
                return True, layer[name]
        return False, None

    def visible(self) -> set[str]:
        return {n for layer in (*self.overrides, self.frames[-1].tree.scope) for n in layer}


@dataclass
class _Header:
    """A node's type, settings mapping and the mark of its type name."""

    type_name: str
    settings: LocatedDict
    mark: Mark


class Planner:
    """Walks trees as build() would, recording faults; shared by load (validation) and build."""

    def __init__(self, trees: dict[str, TreeDef], registry: Registry, errors: list[TreeError]) -> None:
        self.trees = trees
        self.registry = registry
        self.errors = errors
        self._too_deep: set[str] = set()

    def plan(self, tree: TreeDef, overrides: dict[str, Any]) -> Plan | None:
        """The plan of ``tree`` with top-level ``overrides`` (None if it has faults)."""
        before = len(self.errors)
        self._check_overrides(overrides, tree, lambda key: tree.mark, "")
        if len(self.errors) > before:
            return None
        scope = _Scope((_Frame(tree, None),), (overrides,) if overrides else ())
        return self._root(tree, tree.name, scope)

    def _error(self, mark: Mark, path: str, message: str) -> None:
        self.errors.append(mark.error(path, message))

    def _root(self, tree: TreeDef, parent_path: str, scope: _Scope) -> Plan | None:
        if tree.root_mark is None:
            return None
        header = self._header(tree.root, tree.root_mark, parent_path)
        if header is None:
            return None
        return self._node(header, f"{parent_path}/{self._name(header, scope)}", parent_path, scope)

    def _header(self, raw: Any, mark: Mark, parent_path: str) -> _Header | None:
        if isinstance(raw, str):
            return _Header(raw, LocatedDict(mark), mark)
        if isinstance(raw, LocatedDict) and len(raw) == 1:
            ((type_name, settings),) = raw.items()
            type_mark = raw.key_marks[type_name]
            if not isinstance(type_name, str):
                self._error(type_mark, parent_path, f"a node type must be a name, got {describe(type_name)}")
                return None
            if settings is None:
                return _Header(type_name, LocatedDict(type_mark), type_mark)
            if isinstance(settings, LocatedDict):
                return _Header(type_name, settings, type_mark)
            self._error(raw.value_marks[type_name], parent_path,
                        f"settings of {type_name!r} must be a mapping, got {describe(to_plain(settings))}")
            return None
        if isinstance(raw, LocatedDict):
            got = f"a mapping with keys {', '.join(repr(k) for k in raw)}" if raw else "an empty mapping"
            first = next(iter(raw), None)
            if isinstance(first, str) and raw[first] is None:
                got += f" (are the settings indented under {first!r}?)"
        else:
            got = describe(to_plain(raw))
        self._error(mark, parent_path,
                    f"a node must be a type name or a single-key mapping {{Type: settings}}, got {got}")
        return None

    def _name(self, header: _Header, scope: _Scope) -> str:
        """The node's name: its ``name`` setting, a Subtree's tree name, else its type name."""
        name = header.settings.get("name")
        if isinstance(name, str) and name:
            return name
        tree = header.settings.get("tree")
        if header.type_name == SUBTREE and isinstance(tree, str):
            ref = REF.match(tree)
            found, value = scope.lookup(ref[1]) if ref else (True, tree)
            if found and isinstance(value, str):
                return value
        return header.type_name

    def _node(self, header: _Header, path: str, parent_path: str, scope: _Scope) -> Plan | None:
        before = len(self.errors)
        if path.count("/") > MAX_TREE_DEPTH:
            if header.mark.file not in self._too_deep:  # once per file: a chain reached from each of its trees
                self._too_deep.add(header.mark.file)
                self._error(header.mark, "…/" + "/".join(parent_path.split("/")[-3:]),
                            f"the tree nests deeper than {MAX_TREE_DEPTH} nodes (Subtrees expanded)")
            return None
        settings = header.settings
        if "name" in settings and not (isinstance(settings["name"], str) and settings["name"]
                                       and "/" not in settings["name"]):
            self._error(settings.value_marks["name"], path,
                        f"`name` must be a non-empty string without '/', got {describe(to_plain(settings['name']))}")
        if header.type_name == SUBTREE:
            return self._subtree(header, path, scope, before)
        spec = self.registry.get(header.type_name)
        if spec is None:
            known = [*self.registry.names(), SUBTREE]
            self._error(header.mark, parent_path,
                        f"unknown node type {header.type_name!r}{did_you_mean(header.type_name, known)}")
            return None
        params = self._params(header, spec.params_spec, path, scope)
        params_ok = len(self.errors) == before
        children, names = self._children(header, spec, path, scope)
        if spec.validate is not None and params_ok:
            for key, message in spec.validate(params, names):
                self._error(settings.value_marks.get(key, header.mark) if key else header.mark, path, message)
        if len(self.errors) > before:
            return None
        meta = NodeMeta(header.type_name, path, params, header.mark.file, header.mark.line, header.mark.col,
                        spec=spec)
        return Plan(self._name(header, scope), meta, spec, children)

    def _params(self, header: _Header, params_spec: dict[str, ParamInfo], path: str, scope: _Scope) -> dict[str, Any]:
        """The node's parameters: validated, ``$name`` resolved, defaults filled in."""
        settings, out = header.settings, {}
        for key, raw in settings.items():
            if key in RESERVED:
                continue
            info = params_spec.get(key)
            if info is None:
                message = (f"unknown parameter {key!r} for {header.type_name}{did_you_mean(str(key), params_spec)}"
                           if params_spec else f"{header.type_name} takes no parameters, got {key!r}")
                self._error(settings.key_marks[key], path, message)
                continue
            mark = settings.value_marks[key]
            ok, value = self._resolve(raw, mark, path, scope)
            if not ok:
                continue
            problem, value = check_value(info, value)
            if problem is None:
                out[key] = value
            else:
                source = f" (from {raw!r})" if isinstance(raw, str) and REF.match(raw) else ""
                self._error(mark, path, f"parameter {key!r} {problem}{source}")
        for key, info in params_spec.items():
            if key in settings:
                continue
            if info.required and not info.has_default:
                self._error(header.mark, path, f"missing required parameter {key!r}")
            else:
                out[key] = copy.deepcopy(info.default_value)
        return {key: out[key] for key in params_spec if key in out}

    def _resolve(self, raw: Any, mark: Mark, path: str, scope: _Scope) -> tuple[bool, Any]:
        """``raw`` as a plain value with every ``$name`` inside it resolved in ``scope``."""
        if isinstance(raw, str):
            ref = REF.match(raw)
            if ref is None:
                return True, raw
            found, value = scope.lookup(ref[1])
            if not found:
                hint = did_you_mean(raw, [f"${n}" for n in scope.visible()])
                self._error(mark, path, f"unresolved reference {raw!r}{hint}")
            return found, copy.deepcopy(value)
        if isinstance(raw, LocatedList):
            results = [self._resolve(v, m, path, scope) for v, m in zip(raw, raw.item_marks)]
            return all(ok for ok, _ in results), [v for _, v in results]
        if isinstance(raw, LocatedDict):
            entries = {k: self._resolve(v, raw.value_marks[k], path, scope) for k, v in raw.items()}
            return all(ok for ok, _ in entries.values()), {k: v for k, (_, v) in entries.items()}
        return True, raw

    def _children(self, header: _Header, spec: NodeSpec, path: str, scope: _Scope) -> tuple[list[Plan], list[str]]:
        """Planned children and the names of all children written (for ``validate``)."""
        settings, type_name = header.settings, header.type_name
        if spec.kind is NodeKind.LEAF:
            for key in ("child", "children"):
                if key in settings:
                    self._error(settings.key_marks[key], path, f"leaf {type_name} takes no children")
            return [], []
        if spec.kind is NodeKind.DECORATOR:
            if "children" in settings:
                given = settings["children"]
                message = (f"{type_name} takes exactly 1 child, got {len(given)}"
                           if isinstance(given, list) and len(given) != 1
                           else f"{type_name} takes a `child`, not `children`")
                self._error(settings.key_marks["children"], path, message)
                return [], []
            if "child" not in settings:
                self._error(header.mark, path, f"{type_name} needs a `child`")
                return [], []
            raws = [(settings["child"], settings.value_marks["child"])]
        else:
            if "child" in settings:
                self._error(settings.key_marks["child"], path, f"{type_name} takes `children` (a list), not `child`")
                return [], []
            given = settings.get("children")
            if given is None and spec.min_children > 0:
                self._error(header.mark, path, f"{type_name} needs `children`")
                return [], []
            if given is not None and not isinstance(given, LocatedList):
                self._error(settings.value_marks["children"], path,
                            f"`children` must be a list of nodes, got {describe(to_plain(given))}")
                return [], []
            raws = list(zip(given, given.item_marks)) if given is not None else []
            count_ok = len(raws) >= spec.min_children and (spec.max_children is None or len(raws) <= spec.max_children)
            if not count_ok:
                self._error(settings.key_marks.get("children", header.mark), path,
                            f"{type_name} takes {_count_phrase(spec.min_children, spec.max_children)}, got {len(raws)}")
        plans, names, seen = [], [], dict[str, int]()  # a dict: a Counter is slow to make, once per composite
        for raw, mark in raws:
            child = self._header(raw, mark, path)
            if child is None:
                continue
            name = self._name(child, scope)
            names.append(name)
            seen[name] = seen.get(name, 0) + 1
            suffix = f"#{seen[name]}" if seen[name] > 1 else ""
            plan = self._node(child, f"{path}/{name}{suffix}", path, scope)
            if plan is not None:
                plans.append(plan)
        return plans, names

    def _subtree(self, header: _Header, path: str, scope: _Scope, before: int) -> Plan | None:
        settings = header.settings
        for key in ("child", "children"):
            if key in settings:
                self._error(settings.key_marks[key], path,
                            "Subtree takes no children (its child is the referenced tree)")
        params = self._params(header, SUBTREE_PARAMS, path, scope)
        name = params.get("tree")
        if name is None:
            return None
        target = self.trees.get(name)
        if target is None:
            self._error(settings.value_marks["tree"], path, f"unknown tree {name!r}{did_you_mean(name, self.trees)}")
            return None
        if self._is_cycle(scope, target, header.mark, path):
            return None
        overrides = params.get("params") or {}
        given = settings.get("params")

        def mark_of(key: Any) -> Mark:
            return given.key_marks[key] if isinstance(given, LocatedDict) else settings.value_marks["params"]

        self._check_overrides(overrides, target, mark_of, path)
        if len(self.errors) > before:
            return None
        inner = _Scope((*scope.frames, _Frame(target, (header.mark, path))), (overrides, *scope.overrides))
        root = self._root(target, path, inner)
        if root is None:
            return None
        meta = NodeMeta(SUBTREE, path, params, header.mark.file, header.mark.line, header.mark.col, subtree=name,
                        spec=self.registry.get(SUBTREE))
        return Plan(self._name(header, scope), meta, None, [root])

    def _check_overrides(self, overrides: dict[str, Any], target: TreeDef,
                         mark_of: typing.Callable[[Any], Mark], path: str) -> None:
        for key in overrides:
            if key not in target.scope:
                self._error(mark_of(key), path, f"tree {target.name!r} has no parameter {key!r} to override"
                                                f"{did_you_mean(str(key), target.scope)}")

    def _is_cycle(self, scope: _Scope, target: TreeDef, mark: Mark, path: str) -> bool:
        """Record a cycle if ``target`` is being expanded already; reported once, in a canonical form.

        The ring starts at its earliest-defined tree and is reported at the Subtree node that closes
        it, so every expansion that meets the same cycle produces the same error.
        """
        names = [frame.tree.name for frame in scope.frames]
        if target.name not in names:
            return False
        frames = scope.frames[names.index(target.name):]
        entered_by = [(mark, path), *(frame.via for frame in frames[1:])]
        start = min(range(len(frames)), key=lambda i: frames[i].tree.order)
        ring = [frame.tree.name for frame in (*frames[start:], *frames[:start])]
        at_mark, at_path = entered_by[start]
        self._error(at_mark, at_path, "subtree cycle: " + " -> ".join([*ring, ring[0]]))
        return True


def _count_phrase(low: int, high: int | None) -> str:
    def children(n: int) -> str:
        return f"{n} child" if n == 1 else f"{n} children"

    if high is None:
        return f"at least {children(low)}"
    if low == high:
        return f"exactly {children(low)}"
    return f"at most {children(high)}" if low == 0 else f"{low} to {children(high)}"


def tidy(errors: list[TreeError]) -> list[TreeError]:
    """One error per (location, message) — the one with the shortest node path — sorted by location.

    A fault inside a tree is met again wherever that tree is expanded as a subtree; it is reported
    once, under the path of the tree that defines it.
    """
    best: dict[tuple[str, int, int, str], TreeError] = {}
    for error in errors:
        key = (error.file, error.line, error.col, error.message)
        if key not in best or error.path.count("/") < best[key].path.count("/"):
            best[key] = error
    return sorted(best.values(), key=lambda e: (e.file, e.line, e.col))
