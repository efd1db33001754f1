"""The per-tick dump: every node's status, the blackboard activity and feedback, one JSON line a tick.

:class:`TickRecorder` turns on py_trees' blackboard activity stream and, after each tree tick,
writes what happened: the status of every node (INVALID included, so a record alone shows which
branches did not run), who wrote (and optionally read) which blackboard key with what value, and
the nodes' feedback messages. Accesses are attributed to node *paths* by mapping each blackboard
client's unique id to the behaviour that owns it, so the dump says ``harvest/Harvest/Attempt/Detect``
rather than a client name that may be shared. Values are summarised (:func:`summarise_value`) so a
depth image costs a few numbers, not megabytes. :func:`tree_structure` gives the static shape the
records refer to, with the same ``n<k>`` ids as :func:`harvest_bt.viz.dot.to_dot`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import json
import math
import os
import typing
from pathlib import Path
from types import TracebackType
from typing import Any, TextIO

import numpy as np
from py_trees.behaviour import Behaviour
from py_trees.blackboard import ActivityStream, ActivityType, Blackboard

from harvest_bt.outputs import write_failure

from .paths import node_kind, node_params, node_subtree, node_type, walk

# The stream pops its newest item when full, so it is sized for the busiest tick; it is cleared each tick.
ACTIVITY_STREAM_SIZE = 100_000
MODIFICATIONS = {ActivityType.INITIALISED.value, ActivityType.WRITE.value, ActivityType.UNSET.value}
SMALL_ARRAY = 16
MAX_ITEMS = 20
MAX_TEXT = 200
MAX_DEPTH = 3


def _text(value: Any) -> str:
    """``str(value)`` cut at MAX_TEXT characters; a placeholder if ``str`` itself fails."""
    try:
        text = str(value)
    except Exception:  # noqa: BLE001 - a broken __str__ must not break the dump
        text = f"<{type(value).__name__}>"
    return text if len(text) <= MAX_TEXT else text[:MAX_TEXT] + "…"


def _float(value: float) -> float | str:
    """A float rounded to 6 significant digits; NaN and infinities as the strings JSON lacks."""
    if math.isnan(value):
        return "nan"
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return float(f"{value:.6g}")


def _rounded(value: Any) -> Any:
    """A nested list from ``ndarray.tolist()`` with its floats rounded."""
    if isinstance(value, list):
        return [_rounded(v) for v in value]
    return _float(value) if isinstance(value, float) else value


def _array(value: np.ndarray) -> Any:
    """Small arrays as (rounded) nested lists; large ones as shape, dtype and a few statistics."""
    if value.size <= SMALL_ARRAY and value.dtype.kind in "biuf":
        return _rounded(value.tolist())
    summary: dict[str, Any] = {"shape": list(value.shape), "dtype": str(value.dtype)}
    if value.dtype.kind == "b":
        summary["true"] = int(np.count_nonzero(value))
    elif value.dtype.kind in "iuf" and value.size:
        finite = value[np.isfinite(value)] if value.dtype.kind == "f" else value
        if finite.size:
            summary.update(min=_float(float(finite.min())), max=_float(float(finite.max())),
                           mean=_float(float(finite.mean())))
    return summary


def _summarise(value: Any, depth: int) -> Any:
    """:func:`summarise_value` at nesting ``depth``."""
    if value is None or isinstance(value, (bool, int)):
        return value
    if isinstance(value, float):
        return _float(value)
    if isinstance(value, str):
        return _text(value)
    if isinstance(value, enum.Enum):
        return value.name
    if isinstance(value, np.generic):
        return _summarise(value.item(), depth)
    if isinstance(value, np.ndarray):
        return _array(value)
    if depth >= MAX_DEPTH:
        return _text(value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _summarise(getattr(value, f.name, None), depth + 1) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        items = list(value.items())
        out = {_text(k): _summarise(v, depth + 1) for k, v in items[:MAX_ITEMS]}
        if len(items) > MAX_ITEMS:
            out["..."] = f"({len(items) - MAX_ITEMS} more)"
        return out
    if isinstance(value, (list, tuple)):
        out_list = [_summarise(v, depth + 1) for v in value[:MAX_ITEMS]]
        if len(value) > MAX_ITEMS:
            out_list.append(f"... ({len(value) - MAX_ITEMS} more)")
        return out_list
    return _text(value)


def summarise_value(value: Any) -> Any:
    """A small JSON-able stand-in for a blackboard value; never raises.

    Numbers stay numbers (floats to 6 significant digits, NaN/inf as ``"nan"``/``"inf"``); numeric
    arrays of up to 16 elements become lists, larger ones ``{"shape", "dtype", "min", "max", "mean"}``
    (bool arrays ``{"shape", "dtype", "true"}``); dataclasses become dicts of their fields and lists
    their first 20 elements, down to depth 3; anything else is ``str()`` cut at 200 characters.
    """
    try:
        return _summarise(value, 0)
    except Exception:  # noqa: BLE001 - the dump must survive any value
        return f"<{type(value).__name__}>"


def tree_structure(root: Behaviour) -> dict[str, Any]:
    """The static tree as nested dicts (``id``, ``path``, ``name``, ``type``, ``kind``, ``params``,
    ``subtree``, ``children``); ids are ``n<k>`` in pre-order, as in :func:`~harvest_bt.viz.dot.to_dot`."""
    numbered = list(walk(root))
    index = {id(node): k for k, (_, node) in enumerate(numbered)}
    paths = {id(node): path for path, node in numbered}

    def build(node: Behaviour) -> dict[str, Any]:
        return {
            "id": f"n{index[id(node)]}",
            "path": paths[id(node)],
            "name": node.name,
            "type": node_type(node),
            "kind": node_kind(node),
            "params": summarise_value(node_params(node)),
            "subtree": node_subtree(node),
            "children": [build(child) for child in node.children],
        }

    return build(root)


def load_records(path: str | Path) -> list[dict[str, Any]]:
    """Read back a ``ticks.jsonl`` written by :class:`TickRecorder`."""
    with open(path, encoding="utf-8") as handle:
        return [json.loads(line) for line in handle if line.strip()]


class TickRecorder:
    """Records one dict per tree tick (see :meth:`record`), optionally as JSON lines to ``path``.

    ``reads=True`` also records blackboard reads and other non-modifying accesses; initialisations,
    writes and unsets are always recorded.
    """

    def __init__(self, root: Behaviour, path: Path | None = None, reads: bool = False) -> None:
        self.root = root
        self.reads = reads
        self.records: list[dict[str, Any]] = []
        self._owns_stream = Blackboard.activity_stream is None
        self._stream().clear()
        self._file: TextIO | None = None
        self.path = Path(path) if path is not None else None
        self.write_error: str | None = None  # the first failed write; the file is not written after it
        self._complete = 0  # bytes of the file that hold whole records
        if self.path is not None:
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._file = open(self.path, "w", encoding="utf-8")  # noqa: SIM115 - closed in close()
            except OSError as exc:
                self.write_error = write_failure(exc, self.path)

    @staticmethod
    def _stream() -> ActivityStream:
        """The activity stream, (re-)enabled if absent (``Blackboard.clear()`` deletes it)."""
        if Blackboard.activity_stream is None:
            Blackboard.enable_activity_stream(maximum_size=ACTIVITY_STREAM_SIZE)
        stream = typing.cast(ActivityStream, Blackboard.activity_stream)
        stream.maximum_size = max(stream.maximum_size, ACTIVITY_STREAM_SIZE)
        return stream

    def record(self, tick: int, t: float) -> dict[str, Any]:
        """Build, store and write the record of the tick just run; then clear the activity stream."""
        owners: dict[Any, str] = {}
        statuses: dict[str, str] = {}
        feedback: dict[str, str] = {}
        for path, node in walk(self.root):
            statuses[path] = node.status.name
            if node.feedback_message:
                feedback[path] = str(node.feedback_message)
            for client in node.blackboards:
                owners[client.unique_identifier] = path
        stream = self._stream()
        activity = [
            {"key": item.key, "by": owners.get(item.client_id, item.client_name), "op": item.activity_type,
             "value": summarise_value(item.current_value)}
            for item in stream.data
            if self.reads or item.activity_type in MODIFICATIONS
        ]
        stream.clear()
        stamp = float(t) if math.isfinite(t) else _float(float(t))  # full precision: times grow large
        entry = {"tick": tick, "t": stamp, "root": self.root.status.name, "status": statuses,
                 "activity": activity, "feedback": feedback}
        self.records.append(entry)
        if self._file is not None:
            try:
                self._file.write(json.dumps(entry, ensure_ascii=False) + "\n")
                self._file.flush()
                self._complete = self._file.tell()
            except OSError as exc:  # the run goes on (the records stay in memory); the failure is reported
                self.write_error = f"{write_failure(exc, self.path)} (at tick {tick})"
                self._close_file()
                with contextlib.suppress(OSError):  # keep whole lines only: the ticks before this one
                    os.truncate(self.path, self._complete)
        return entry

    def _close_file(self) -> None:
        file, self._file = self._file, None
        with contextlib.suppress(OSError):  # the flush of a full disk fails again: already reported
            file.close()

    def close(self) -> None:
        """Close the file; turn the activity stream off again if this recorder turned it on."""
        if self._file is not None:
            self._close_file()
        if self._owns_stream:
            Blackboard.disable_activity_stream()
            self._owns_stream = False

    def __enter__(self) -> TickRecorder:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
