"""Named behaviour trees from YAML: :class:`TreeLibrary`.

A library is loaded from tree files and directories (by default the shipped ``harvest_bt.trees``
plus ``HARVEST_BT_TREE_PATH``). Loading validates every tree completely — node types, parameters
against their :class:`~harvest_bt.tree.spec.ParamInfo`, child counts, ``$name`` references, Subtree
references with their overrides, cycles — by planning each tree exactly as :meth:`TreeLibrary.build`
would, without instantiating anything, and raises one :class:`TreeLoadError` listing every fault.
:meth:`TreeLibrary.build` then plans again (with the caller's overrides) and instantiates fresh
py_trees nodes through the registered ``NodeSpec.build`` callables, attaching a
:class:`~harvest_bt.tree.spec.NodeMeta` to each as ``node.hbt``.

The format is described in the project README; in short::

    include: [params.yaml]          # params files merged first (later wins), own params last
    params: {T_max: 5}              # referenced as "$T_max" in any parameter value
    trees:
      harvest:
        description: "..."
        root:
          Sequence:
            name: Attempt
            memory: true
            children:
              - Detect
              - TrackTarget: {T_max: $T_max}
              - Subtree: {tree: approach, params: {T_max: 0}}

``$name`` resolves in the override stack of the enclosing Subtree calls (innermost first), then in the
params scope of the file defining the tree being built.
"""

from __future__ import annotations

import copy
import importlib.util
import os
import re
import typing
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import py_trees

from . import located_yaml
from .errors import TreeError, TreeLoadError, did_you_mean
from .located_yaml import LocatedDict, LocatedList, Mark, to_plain
from .plugins import default_registry
from .registry import SUBTREE, SUBTREE_PARAMS, NodeKind, NodeSpec, Registry
from .spec import NodeMeta, ParamInfo
from .values import check_value, describe, type_name

ENV_TREE_PATH = "HARVEST_BT_TREE_PATH"

_REF = re.compile(r"^\$([A-Za-z_][A-Za-z0-9_]*)$")
_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_TOP_KEYS = ("include", "params", "trees")
_TREE_KEYS = ("root", "description")
_RESERVED = ("name", "child", "children")


def shipped_trees_dir() -> Path | None:
    """The directory of the ``harvest_bt.trees`` package (the shipped trees), None if not installed.

    Read from the package's import spec rather than ``importlib.resources.files``, which gives no
    file-system path when the package is installed as a namespace package (no ``__init__.py``).
    """
    spec = importlib.util.find_spec("harvest_bt.trees")
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(next(iter(spec.submodule_search_locations)))


def default_tree_paths() -> list[Path]:
    """The shipped trees directory, then each entry of ``HARVEST_BT_TREE_PATH`` (a dir or a file)."""
    shipped = shipped_trees_dir()
    extra = [Path(p) for p in os.environ.get(ENV_TREE_PATH, "").split(os.pathsep) if p]
    return ([shipped] if shipped is not None else []) + extra


# ---------------------------------------------------------------------------------------------
# files


@dataclass
class _TreeDef:
    """One tree as written: where it is, its params scope and its raw root node."""

    name: str
    file: str
    path: Path
    scope: dict[str, Any]
    mark: Mark
    description: str
    root: Any
    root_mark: Mark | None
    order: int


class _Sources:
    """Parses each file once and computes its params scope (includes merged, then its own params)."""

    def __init__(self, errors: list[TreeError]) -> None:
        self.errors = errors
        self._docs: dict[Path, LocatedDict | None] = {}
        self._scopes: dict[Path, dict[str, Any]] = {}

    def document(self, path: Path, file: str) -> LocatedDict | None:
        """The file's top-level mapping (None if it is unusable; the faults are recorded)."""
        if path in self._docs:
            return self._docs[path]
        doc = located_yaml.read(path, file)
        self.errors.extend(doc.errors)
        data = doc.value if isinstance(doc.value, LocatedDict) else None
        if data is None and doc.mark is not None:
            self.errors.append(doc.mark.error(
                "", f"the top level must be a mapping with `trees` and/or `params`, got {type_name(doc.value)}"))
        for key in data or ():
            if key not in _TOP_KEYS:
                self.errors.append(data.key_marks[key].error(
                    "", f"unknown top-level key {key!r}{did_you_mean(str(key), _TOP_KEYS)}"))
        self._docs[path] = data
        return data

    def scope(self, path: Path, file: str, including: tuple[Path, ...] = ()) -> dict[str, Any]:
        """The params visible in the file: its includes' scopes in order, then its own ``params``."""
        if path in self._scopes:
            return self._scopes[path]
        data = self.document(path, file)
        scope: dict[str, Any] = {}
        if data is not None:
            for inc_path, inc_file in self._includes(data, file, (*including, path)):
                scope.update(self.scope(inc_path, inc_file, (*including, path)))
            scope.update(self._own_params(data))
        self._scopes[path] = scope
        return scope

    def _includes(self, data: LocatedDict, file: str, chain: tuple[Path, ...]) -> list[tuple[Path, str]]:
        """The included files (resolved path, shown name), relative to ``file``; faulty ones left out."""
        if data.get("include") is None:
            return []
        items = data["include"]
        if not isinstance(items, LocatedList):
            self.errors.append(data.value_marks["include"].error(
                "", f"`include` must be a list of file names, got {describe(to_plain(items))}"))
            return []
        out = []
        for item, mark in zip(items, items.item_marks):
            if not isinstance(item, str):
                self.errors.append(mark.error("", f"an include must be a file name, got {describe(to_plain(item))}"))
                continue
            inc_file = str(Path(file).parent / item)
            inc_path = Path(inc_file).resolve()
            if not inc_path.is_file():
                self.errors.append(mark.error("", f"cannot include {item!r}: no such file"))
            elif inc_path in chain:
                names = [p.name for p in chain[chain.index(inc_path):]] + [inc_path.name]
                self.errors.append(mark.error("", "include cycle: " + " -> ".join(names)))
            elif "trees" in (self.document(inc_path, inc_file) or {}):
                self.errors.append(mark.error(
                    "", f"cannot include {item!r}: it defines trees (only params files can be included)"))
            else:
                out.append((inc_path, inc_file))
        return out

    def _own_params(self, data: LocatedDict) -> dict[str, Any]:
        params = data.get("params")
        if params is None:
            return {}
        if not isinstance(params, LocatedDict):
            self.errors.append(data.value_marks["params"].error(
                "", f"`params` must be a mapping of name -> value, got {describe(to_plain(params))}"))
            return {}
        out = {}
        for key, value in params.items():
            if not (isinstance(key, str) and _IDENTIFIER.match(key)):
                self.errors.append(params.key_marks[key].error("", f"parameter name {key!r} is not an identifier"))
                continue
            ref = _find_ref(value, params.value_marks[key])
            if ref is not None:
                self.errors.append(ref[1].error(
                    "", f"parameter {key!r}: a params value cannot refer to another parameter ({ref[0]!r})"))
                continue
            out[key] = to_plain(value)
        return out


def _find_ref(value: Any, mark: Mark) -> tuple[str, Mark] | None:
    """The first ``$name`` string inside ``value`` and its mark, if any."""
    if isinstance(value, str):
        return (value, mark) if _REF.match(value) else None
    if isinstance(value, LocatedList):
        pairs: list[tuple[Any, Mark]] = list(zip(value, value.item_marks))
    elif isinstance(value, LocatedDict):
        pairs = [(v, value.value_marks[k]) for k, v in value.items()]
    else:
        return None
    for item, item_mark in pairs:
        found = _find_ref(item, item_mark)
        if found is not None:
            return found
    return None


def _expand_paths(paths: Sequence[Path | str], errors: list[TreeError]) -> list[tuple[Path, str]]:
    """Files to load as (resolved path, name shown in messages): dirs give their sorted *.yaml."""
    out: list[tuple[Path, str]] = []
    seen: set[Path] = set()
    for given in map(Path, paths):
        if given.is_dir():
            entries = sorted(p for p in given.glob("*.yaml") if p.is_file())
        elif given.is_file():
            entries = [given]
        else:
            errors.append(TreeError(str(given), 0, 0, "", "no such file or directory"))
            continue
        for entry in entries:
            resolved = entry.resolve()
            if resolved not in seen:
                seen.add(resolved)
                out.append((resolved, str(entry)))
    return out


def _collect_trees(files: list[tuple[Path, str]], sources: _Sources, errors: list[TreeError]) -> dict[str, _TreeDef]:
    """Every tree defined by the files (the first definition of a name wins; a second is an error)."""
    trees: dict[str, _TreeDef] = {}
    for path, file in files:
        data = sources.document(path, file)
        scope = sources.scope(path, file)
        if data is None or "trees" not in data:
            continue
        entries = data["trees"]
        if not isinstance(entries, LocatedDict):
            errors.append(data.value_marks["trees"].error(
                "", f"`trees` must be a mapping of tree name -> tree, got {describe(to_plain(entries))}"))
            continue
        for name, body in entries.items():
            mark = entries.key_marks[name]
            if not (isinstance(name, str) and name and "/" not in name):
                errors.append(mark.error("", f"tree name {name!r} must be a non-empty string without '/'"))
                continue
            if name in trees:
                first = trees[name]
                errors.append(mark.error(
                    "", f"tree {name!r} is already defined in {first.file}:{first.mark.line}:{first.mark.col}"))
                continue
            if not isinstance(body, LocatedDict):
                errors.append(entries.value_marks[name].error(
                    "", f"tree {name!r} must be a mapping with `root`, got {describe(to_plain(body))}"))
                continue
            for key in body:
                if key not in _TREE_KEYS:
                    errors.append(body.key_marks[key].error(
                        "", f"unknown key {key!r} in tree {name!r}{did_you_mean(str(key), _TREE_KEYS)}"))
            description = body.get("description", "")
            if not isinstance(description, str):
                errors.append(body.value_marks["description"].error(
                    "", f"`description` must be a string, got {describe(to_plain(description))}"))
                description = ""
            if "root" not in body:
                errors.append(mark.error("", f"tree {name!r} has no `root`"))
            trees[name] = _TreeDef(name, file, path, scope, mark, description, body.get("root"),
                                   body.value_marks.get("root"), len(trees))
    return trees


# ---------------------------------------------------------------------------------------------
# planning: the tree as build() would make it, as data


@dataclass
class _Plan:
    """One node to build: its name, metadata, type (None for a Subtree node) and children."""

    name: str
    meta: NodeMeta
    spec: NodeSpec | None
    children: list[_Plan]


@dataclass(frozen=True)
class _Frame:
    """A tree being expanded, and the Subtree node (mark, path) that entered it (None at the top)."""

    tree: _TreeDef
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


class _Planner:
    """Walks trees as build() would, recording faults; shared by load (validation) and build."""

    def __init__(self, trees: dict[str, _TreeDef], registry: Registry, errors: list[TreeError]) -> None:
        self.trees = trees
        self.registry = registry
        self.errors = errors

    def plan(self, tree: _TreeDef, overrides: dict[str, Any]) -> _Plan | None:
        """The plan of ``tree`` with top-level ``overrides`` (None if it has faults)."""
        before = len(self.errors)
        self._check_overrides(overrides, tree, lambda key: tree.mark, "")
        if len(self.errors) > before:
            return None
        scope = _Scope((_Frame(tree, None),), (overrides,) if overrides else ())
        return self._root(tree, tree.name, scope)

    def _error(self, mark: Mark, path: str, message: str) -> None:
        self.errors.append(mark.error(path, message))

    def _root(self, tree: _TreeDef, parent_path: str, scope: _Scope) -> _Plan | None:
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
            ref = _REF.match(tree)
            found, value = scope.lookup(ref[1]) if ref else (True, tree)
            if found and isinstance(value, str):
                return value
        return header.type_name

    def _node(self, header: _Header, path: str, parent_path: str, scope: _Scope) -> _Plan | None:
        before = len(self.errors)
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
        return _Plan(self._name(header, scope), meta, spec, children)

    def _params(self, header: _Header, params_spec: dict[str, ParamInfo], path: str, scope: _Scope) -> dict[str, Any]:
        """The node's parameters: validated, ``$name`` resolved, defaults filled in."""
        settings, out = header.settings, {}
        for key, raw in settings.items():
            if key in _RESERVED:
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
                source = f" (from {raw!r})" if isinstance(raw, str) and _REF.match(raw) else ""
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
            ref = _REF.match(raw)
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

    def _children(self, header: _Header, spec: NodeSpec, path: str, scope: _Scope) -> tuple[list[_Plan], list[str]]:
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
        plans, names, seen = [], [], Counter[str]()
        for raw, mark in raws:
            child = self._header(raw, mark, path)
            if child is None:
                continue
            name = self._name(child, scope)
            names.append(name)
            seen[name] += 1
            suffix = f"#{seen[name]}" if seen[name] > 1 else ""
            plan = self._node(child, f"{path}/{name}{suffix}", path, scope)
            if plan is not None:
                plans.append(plan)
        return plans, names

    def _subtree(self, header: _Header, path: str, scope: _Scope, before: int) -> _Plan | None:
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
        return _Plan(self._name(header, scope), meta, None, [root])

    def _check_overrides(self, overrides: dict[str, Any], target: _TreeDef,
                         mark_of: typing.Callable[[Any], Mark], path: str) -> None:
        for key in overrides:
            if key not in target.scope:
                self._error(mark_of(key), path, f"tree {target.name!r} has no parameter {key!r} to override"
                                                f"{did_you_mean(str(key), target.scope)}")

    def _is_cycle(self, scope: _Scope, target: _TreeDef, mark: Mark, path: str) -> bool:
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


def _tidy(errors: list[TreeError]) -> list[TreeError]:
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


# ---------------------------------------------------------------------------------------------
# the library


class TreeLibrary:
    """The named trees of a set of YAML files, validated; builds fresh py_trees trees by name."""

    def __init__(self, trees: dict[str, _TreeDef], registry: Registry) -> None:
        self._trees = trees
        self.registry = registry

    @classmethod
    def load(cls, paths: Sequence[Path | str] | None = None, registry: Registry | None = None) -> TreeLibrary:
        """Load and fully validate the trees of ``paths`` (files and/or directories of ``*.yaml``).

        ``paths`` None → :func:`default_tree_paths`; ``registry`` None → the default registry.
        Raises :class:`TreeLoadError` with every fault found in any file or tree.
        """
        registry = default_registry() if registry is None else registry
        errors: list[TreeError] = []
        files = _expand_paths(default_tree_paths() if paths is None else paths, errors)
        trees = _collect_trees(files, _Sources(errors), errors)
        planner = _Planner(trees, registry, errors)
        for tree in trees.values():
            planner.plan(tree, {})
        if errors:
            raise TreeLoadError(_tidy(errors))
        return cls(trees, registry)

    def names(self) -> list[str]:
        """The tree names, sorted."""
        return sorted(self._trees)

    def file_of(self, name: str) -> Path:
        """The (resolved) file defining tree ``name``."""
        return self._tree(name).path

    def description(self, name: str) -> str:
        """The tree's ``description`` ("" if none)."""
        return self._tree(name).description

    def params_of(self, name: str) -> dict[str, Any]:
        """The params scope of the file defining tree ``name`` (includes merged), as a copy."""
        return copy.deepcopy(self._tree(name).scope)

    def build(self, name: str, overrides: dict[str, Any] | None = None) -> py_trees.behaviour.Behaviour:
        """A fresh py_trees tree for ``name``; ``overrides`` act like a Subtree call's ``params``.

        Every node gets ``node.hbt`` (:class:`NodeMeta`; ``file`` is the file name as given to
        :meth:`load`, as in error messages; ``params`` are the resolved values). Raises :class:`TreeLoadError` for an unknown
        tree or override name, a value an override makes invalid, or a node constructor that raises.
        """
        tree = self._tree(name)
        errors: list[TreeError] = []
        plan = _Planner(self._trees, self.registry, errors).plan(tree, dict(overrides or {}))
        node = _materialise(plan, errors) if plan is not None else None
        if node is None:
            raise TreeLoadError(_tidy(errors))
        return node

    def _tree(self, name: str) -> _TreeDef:
        tree = self._trees.get(name)
        if tree is None:
            raise TreeLoadError([TreeError("", 0, 0, "", f"unknown tree {name!r}{did_you_mean(name, self._trees)}")])
        return tree


def _materialise(plan: _Plan, errors: list[TreeError]) -> py_trees.behaviour.Behaviour | None:
    """Instantiate a plan bottom-up; a constructor that raises becomes an error at its node."""
    children = [_materialise(child, errors) for child in plan.children]
    if any(child is None for child in children):
        return None
    meta = plan.meta
    try:
        if plan.spec is None:
            node = py_trees.decorators.PassThrough(name=plan.name, child=children[0])
        else:
            node = plan.spec.build(plan.name, copy.deepcopy(meta.params), children)
    except Exception as exc:  # noqa: BLE001 (any leaf constructor fault is reported at its node)
        errors.append(TreeError(meta.file, meta.line, meta.col, meta.path, f"cannot build {meta.type_name}: {exc}"))
        return None
    node.hbt = meta
    return node
