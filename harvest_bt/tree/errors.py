"""Errors of the YAML tree loader: one located :class:`TreeError` per fault, collected in a
:class:`TreeLoadError`.

The loader never stops at the first fault: it walks every file and every tree and reports all it
finds at once, each pointing at the YAML node to fix (``file:line:col``, 1-based, the format editors
and CI annotations understand) and at the node path inside the tree (``tree/Node/Child``).
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from dataclasses import dataclass


@dataclass(frozen=True)
class TreeError:
    """One fault in a tree file.

    ``line``/``col`` are 1-based; 0 means "no position" (a missing file, an unknown tree name asked
    for by code). ``path`` is the node path (``harvest/Attempt/Track``), empty for file-level faults.
    """

    file: str
    line: int
    col: int
    path: str
    message: str

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}:{self.col}" if self.line else self.file
        parts = [p for p in (where, self.path) if p]
        return ": ".join([*parts, self.message])


def format_errors(errors: Iterable[TreeError]) -> str:
    """All errors, one per line, in the order given."""
    return "\n".join(str(e) for e in errors)


class TreeLoadError(Exception):
    """Raised when tree files cannot be loaded or a tree cannot be built; holds every error found."""

    def __init__(self, errors: list[TreeError]) -> None:
        self.errors = list(errors)
        super().__init__(format_errors(self.errors))


def did_you_mean(word: str, candidates: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest candidate, or an empty string if none is close."""
    close = difflib.get_close_matches(word, list(candidates), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""
