"""Tree files: finding them, parsing each once, the params scope of each file, the trees they define.

Part of the loader (:mod:`harvest_bt.tree.loader`): ``$name`` references are found here, resolved by
the planner (:mod:`harvest_bt.tree.planner`).
"""

from __future__ import annotations

import importlib.util
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any


from . import located_yaml
from .errors import TreeError, did_you_mean
from .located_yaml import LocatedDict, LocatedList, Mark, to_plain
from .values import describe, type_name

ENV_TREE_PATH = "HARVEST_BT_TREE_PATH"

#: a parameter reference: ``$name``
REF = re.compile(r"^\$([A-Za-z_][A-Za-z0-9_]*)$")
_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_TOP_KEYS = ("include", "params", "trees")
_TREE_KEYS = ("root", "description")
#: node settings that are not parameters
RESERVED = ("name", "child", "children")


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




@dataclass
class TreeDef:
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


class TreeSources:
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
            if not inc_path.exists():
                self.errors.append(mark.error("", f"cannot include {item!r}: no such file"))
            elif not inc_path.is_file():
                kind = "a directory" if inc_path.is_dir() else "not a regular file"
                self.errors.append(mark.error("", f"cannot include {item!r}: it is {kind}"))
            elif inc_path in chain:
                names = [p.name for p in chain[chain.index(inc_path):]] + [inc_path.name]
                self.errors.append(mark.error("", "include cycle: " + " -> ".join(names)))
            elif (included := self.document(inc_path, inc_file)) is None:
                self.errors.append(mark.error(
                    "", f"cannot include {item!r}: it is not a YAML params file (see its own error)"))
            elif "trees" in included:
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
            ref = find_ref(value, params.value_marks[key])
            if ref is not None:
                self.errors.append(ref[1].error(
                    "", f"parameter {key!r}: a params value cannot refer to another parameter ({ref[0]!r})"))
                continue
            out[key] = to_plain(value)
        return out


def find_ref(value: Any, mark: Mark) -> tuple[str, Mark] | None:
    """The first ``$name`` string inside ``value`` and its mark, if any."""
    if isinstance(value, str):
        return (value, mark) if REF.match(value) else None
    if isinstance(value, LocatedList):
        pairs: list[tuple[Any, Mark]] = list(zip(value, value.item_marks))
    elif isinstance(value, LocatedDict):
        pairs = [(v, value.value_marks[k]) for k, v in value.items()]
    else:
        return None
    for item, item_mark in pairs:
        found = find_ref(item, item_mark)
        if found is not None:
            return found
    return None


#: the files of a tree directory that are loaded
TREE_FILE_PATTERNS = ("*.yaml", "*.yml")


def expand_paths(paths: Sequence[Path | str], errors: list[TreeError]) -> list[tuple[Path, str]]:
    """Files to load as (resolved path, name shown in messages): dirs give their sorted *.yaml and
    *.yml files (not their subfolders); a directory without any is an error, not a silent no-op."""
    out: list[tuple[Path, str]] = []
    seen: set[Path] = set()
    for given in map(Path, paths):
        if given.is_dir():
            entries = sorted(p for pattern in TREE_FILE_PATTERNS for p in given.glob(pattern) if p.is_file())
            if not entries:
                errors.append(TreeError(str(given), 0, 0, "", f"no tree files ({', '.join(TREE_FILE_PATTERNS)}) "
                                                              "in this directory"))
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


def collect_trees(files: list[tuple[Path, str]], sources: TreeSources, errors: list[TreeError]) -> dict[str, TreeDef]:
    """Every tree defined by the files (the first definition of a name wins; a second is an error)."""
    trees: dict[str, TreeDef] = {}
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
            trees[name] = TreeDef(name, file, path, scope, mark, description, body.get("root"),
                                   body.value_marks.get("root"), len(trees))
    return trees
