"""Which of a label file's classes count as fruit (``classes``; default: all of them).

Label files name their classes as they like — ``apple``, ``ripe``, ``Fruit``, a Roboflow project's
name — and this project's detector has one class, ``fruit``. The user names the classes that count;
an annotation of another class is left out, and a name the file does not have is an error (a typo
must not silently train on nothing). When several classes count, each fruit keeps its class name in
``extra["label"]``, so a converted file still says what it was.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from .shared import fail


@dataclass(frozen=True)
class ClassChoice:
    """The classes of a file (id or index → name) and the ids that count as fruit."""

    names: Mapping[int, str]
    chosen: frozenset[int]

    def label(self, class_id: int) -> dict[str, str]:
        """The extra field that keeps a fruit's class name: ``{"label": name}`` when several classes
        count, else nothing (one class says nothing a fruit needs to keep)."""
        return {"label": self.names[class_id]} if len(self.chosen) > 1 else {}


def choose_classes(path: Path, names: Mapping[int, str], classes: Iterable[str] | None,
                   groups: Iterable[int] = ()) -> ClassChoice:
    """The classes of ``names`` named in ``classes`` (None: every class but the ``groups``, the
    placeholder categories a tool writes above the real ones). A name the file does not have, or an
    empty ``classes``, is an error naming ``path``."""
    if classes is None:
        left_out = set(groups)
        return ClassChoice(names, frozenset(i for i in names if i not in left_out))
    wanted = list(classes)
    if not wanted:
        raise fail(path, "classes: name at least one class that counts as fruit")
    unknown = [c for c in wanted if c not in names.values()]
    if unknown:
        raise fail(path, f"classes: no class {unknown[0]!r} here (the classes: {', '.join(names.values())})")
    return ClassChoice(names, frozenset(i for i, name in names.items() if name in wanted))
