"""YAML → plain Python values that remember where they came from.

The loader must point every error at the YAML node to fix, so it cannot use ``yaml.safe_load``
(which forgets positions). Here a document is composed with PyYAML's ``CSafeLoader`` (libyaml; the
pure-Python ``SafeLoader`` where PyYAML was built without it) and the node
graph converted by hand: mappings become :class:`LocatedDict` and sequences :class:`LocatedList`
(``dict``/``list`` subclasses carrying their own :class:`Mark` and the marks of their keys, values and
items); scalars stay plain Python values (their marks live in the enclosing container). Scalars are
constructed by the SafeLoader itself, so YAML 1.1 typing (ints, floats, bools, null) is PyYAML's.

Faults become :class:`~harvest_bt.tree.errors.TreeError`: syntax errors at the problem mark, duplicate
mapping keys, non-scalar keys, merge keys (``<<``), unsupported tags, an empty file, nesting deeper
than :data:`MAX_DEPTH` (the conversion here is recursive), and a
document whose aliases expand past :data:`MAX_VALUES` values (aliases of lists of aliases grow
exponentially, the "billion laughs"; it is refused before anything is expanded).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import yaml

from .errors import TreeError

_MAP_TAG = "tag:yaml.org,2002:map"
_SEQ_TAG = "tag:yaml.org,2002:seq"
_MERGE_TAG = "tag:yaml.org,2002:merge"

#: the deepest nesting of mappings and sequences a file may have (the harvest tree needs about 45)
MAX_DEPTH = 200
#: the most values (scalars and containers) a document may hold once its aliases are expanded
MAX_VALUES = 1_000_000


class Mark(NamedTuple):
    """A position in a YAML file; ``line``/``col`` are 1-based (a tuple: a large file makes
    hundreds of thousands, and a tuple is made several times faster than a frozen dataclass)."""

    file: str
    line: int
    col: int

    def error(self, path: str, message: str) -> TreeError:
        """A :class:`TreeError` at this position."""
        return TreeError(self.file, self.line, self.col, path, message)


class LocatedDict(dict):
    """A YAML mapping: a ``dict`` with the mark of the mapping and of each key and value."""

    def __init__(self, mark: Mark) -> None:
        super().__init__()
        self.mark = mark
        self.key_marks: dict[Any, Mark] = {}
        self.value_marks: dict[Any, Mark] = {}


class LocatedList(list):
    """A YAML sequence: a ``list`` with the mark of the sequence and of each item."""

    def __init__(self, mark: Mark) -> None:
        super().__init__()
        self.mark = mark
        self.item_marks: list[Mark] = []


@dataclass
class Document:
    """A parsed file: its top-level value and mark (None when empty or unreadable) and its faults."""

    value: Any = None
    mark: Mark | None = None
    errors: list[TreeError] = field(default_factory=list)


#: libyaml's parser through PyYAML when it is there (five times faster on a large file; it refuses
#: nesting beyond its own limit with a ScannerError); PyYAML's pure-Python one otherwise
_Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def _too_deep(root: yaml.Node) -> yaml.Node | None:
    """The first node nested deeper than :data:`MAX_DEPTH` (None if there is none); walked with a
    stack, as the pure-Python composer may already have gone that deep."""
    stack = [(root, 1)]
    seen: set[int] = set()
    while stack:
        node, depth = stack.pop()
        if depth > MAX_DEPTH:
            return node
        if isinstance(node, yaml.ScalarNode) or id(node) in seen:
            continue
        seen.add(id(node))
        children = node.value if isinstance(node, yaml.SequenceNode) else [n for pair in node.value for n in pair]
        stack.extend((child, depth + 1) for child in reversed(children))
    return None


def _expanded_size(root: yaml.Node) -> int:
    """How many values the node graph holds with every alias expanded (each shared node counted
    once per use), computed once per distinct node."""
    sizes: dict[int, int] = {}

    def size(node: yaml.Node) -> int:
        if isinstance(node, yaml.ScalarNode):
            return 1
        known = sizes.get(id(node))
        if known is None:
            children = node.value if isinstance(node, yaml.SequenceNode) else [n for pair in node.value for n in pair]
            known = sizes[id(node)] = 1 + sum(size(child) for child in children)
        return known

    return size(root)


def parse(text: str, file: str) -> Document:
    """Parse one YAML document; ``file`` is the name used in marks and errors."""
    loader = None
    try:
        loader = _Loader(text)  # checks the characters already
        node = loader.get_single_node()
        if node is None:
            return Document(errors=[TreeError(file, 1, 1, "", "file is empty")])
        deep = _too_deep(node)
        if deep is not None:
            start = deep.start_mark
            return Document(errors=[TreeError(file, start.line + 1, start.column + 1, "",
                                              f"invalid YAML: nested deeper than {MAX_DEPTH} levels")])
        if _expanded_size(node) > MAX_VALUES:
            start = node.start_mark
            return Document(errors=[TreeError(file, start.line + 1, start.column + 1, "",
                                              f"invalid YAML: its aliases expand to more than {MAX_VALUES:,} values")])
        converter = _Converter(loader, file)
        value = converter.convert(node)
        return Document(value, converter.mark(node), converter.errors)
    except yaml.MarkedYAMLError as exc:
        return Document(errors=[_yaml_error(exc, file)])
    except yaml.reader.ReaderError as exc:  # a character YAML does not allow (NUL: UTF-16 without its BOM?)
        hint = "; is it UTF-16 without a byte-order mark?" if exc.character == 0 else ""
        return Document(errors=[TreeError(file, 0, 0, "", f"cannot read file: character #x{exc.character:04x} at "
                                                          f"position {exc.position} is not allowed in YAML{hint}")])
    finally:
        if loader is not None:
            loader.dispose()


def read(path: Path, file: str) -> Document:
    """Read and parse the file at ``path``; a read failure is an error too."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        return Document(errors=[TreeError(file, 0, 0, "", f"cannot read file: {exc}")])
    return parse(text, file)


def to_plain(value: Any) -> Any:
    """A deep copy of ``value`` with located containers turned into plain ``dict``/``list``."""
    if isinstance(value, dict):
        return {k: to_plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [to_plain(v) for v in value]
    return value


def _yaml_error(exc: yaml.MarkedYAMLError, file: str) -> TreeError:
    mark = exc.problem_mark or exc.context_mark
    message = f"invalid YAML: {exc.problem or exc.context}"
    if exc.problem and exc.context:
        at = f" at {exc.context_mark.line + 1}:{exc.context_mark.column + 1}" if exc.context_mark else ""
        message += f" ({exc.context}{at})"
    return TreeError(file, mark.line + 1 if mark else 0, mark.column + 1 if mark else 0, "", message)


class _Converter:
    """Turns a composed node graph into located values, collecting faults instead of raising."""

    def __init__(self, loader: yaml.SafeLoader, file: str) -> None:
        self.loader = loader
        self.file = file
        self.errors: list[TreeError] = []

    def mark(self, node: yaml.Node) -> Mark:
        return Mark(self.file, node.start_mark.line + 1, node.start_mark.column + 1)

    def convert(self, node: yaml.Node) -> Any:
        if isinstance(node, yaml.ScalarNode):
            try:  # the tag's constructor itself: construct_object's bookkeeping is for collections
                construct = self.loader.yaml_constructors.get(node.tag)
                return construct(self.loader, node) if construct else self.loader.construct_object(node)
            except yaml.MarkedYAMLError as exc:
                self.errors.append(_yaml_error(exc, self.file))
                return None
        if node.tag not in (_MAP_TAG, _SEQ_TAG):
            self.errors.append(self.mark(node).error("", f"invalid YAML: unsupported tag {node.tag!r}"))
            return None
        if isinstance(node, yaml.SequenceNode):
            items = LocatedList(self.mark(node))
            for item in node.value:
                items.append(self.convert(item))
                items.item_marks.append(self.mark(item))
            return items
        return self._mapping(node)

    def _mapping(self, node: yaml.MappingNode) -> LocatedDict:
        out = LocatedDict(self.mark(node))
        for key_node, value_node in node.value:
            key_mark = self.mark(key_node)
            if not isinstance(key_node, yaml.ScalarNode):
                self.errors.append(key_mark.error("", "invalid YAML: a mapping key must be a plain value"))
                continue
            if key_node.tag == _MERGE_TAG:
                self.errors.append(key_mark.error("", "invalid YAML: merge keys ('<<') are not supported"))
                continue
            key = self.convert(key_node)
            if key in out:
                first = out.key_marks[key]
                self.errors.append(key_mark.error("", f"duplicate key {key!r} (first at {first.line}:{first.col})"))
                continue
            out[key] = self.convert(value_node)
            out.key_marks[key] = key_mark
            out.value_marks[key] = self.mark(value_node)
        return out
