"""A run's output directory: one writer at a time, the previous run's files cleared, each small file
written whole or not at all, and a failed write said in one line ("disk full while writing X").

``harvest-bt run`` streams ``ticks.jsonl`` while the tree runs and writes the rest when it ends
(:mod:`harvest_bt.run`). Two runs into one ``--out`` would interleave their streams, so the directory
is claimed with an advisory lock (``flock`` on ``.harvest-bt.lock``, released by the kernel when the
process dies: a killed run never leaves it locked) and a second writer is refused. What a new run
writes replaces the previous run's files of the same names; they are removed first, so no overlay of
an older run is left beside the new ones. Files of other names are never touched. The streamed
files can fill a disk before the run ends; the claim therefore holds :data:`RESERVE_BYTES` in a
reserve file, given back just before the summary files are written, so that they still fit.
"""

from __future__ import annotations

import errno
import fcntl
import io
import os
import shutil
from pathlib import Path
from typing import IO

#: the names a run writes into its output directory (cleared when a new run claims it)
RUN_OUTPUTS = ("ticks.jsonl", "attempts.json", "summary.json", "replay.html", "trace.npz", "tree.svg", "overlays")
LOCK_FILE = ".harvest-bt.lock"
RESERVE_FILE = ".harvest-bt.reserve"
#: disk space held back for attempts.json and summary.json (about 0.4 kB per attempt)
RESERVE_BYTES = 256 * 1024


class OutputError(OSError):
    """An output directory or file that cannot be used, in one line (an OSError: what catches a
    failed write catches it)."""


def write_failure(exc: OSError, path: Path | str) -> str:
    """A failed write in one line: "disk full while writing X", else the system's reason."""
    if exc.errno == errno.ENOSPC:
        return f"disk full while writing {path}"
    if exc.errno == errno.EDQUOT:
        return f"disk quota exceeded while writing {path}"
    return f"cannot write {path}: {exc.strerror or exc}"


def write_atomic(path: Path, data: str | bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file renamed over it: the file is whole or
    absent (the previous one kept) however the write fails; OutputError in one line when it does."""
    tmp = path.with_name(f".{path.name}.partial")
    try:
        with open(tmp, "wb") as handle:
            handle.write(data.encode("utf-8") if isinstance(data, str) else data)
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise OutputError(write_failure(exc, path)) from exc


def npz_bytes(arrays: dict) -> bytes:
    """``arrays`` as the bytes of a compressed .npz (for :func:`write_atomic`)."""
    import numpy as np

    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return buffer.getvalue()


def _make_dir(path: Path) -> None:
    try:
        if path.exists() and not path.is_dir():
            raise OutputError(f"output directory {path} is a file")
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the output directory {path}: {exc.strerror or exc}") from exc


def _lock(path: Path) -> IO[str]:
    """The open, locked lock file of ``path``; OutputError when another process holds it."""
    try:
        handle = open(path / LOCK_FILE, "a+", encoding="utf-8")  # noqa: SIM115 - closed by OutputDir
    except OSError as exc:
        raise OutputError(f"cannot write into the output directory {path}: {exc.strerror or exc}") from exc
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.seek(0)
        owner = handle.read().strip() or "?"
        handle.close()
        raise OutputError(f"{path} is being written by another harvest-bt run (pid {owner}); "
                          f"wait for it to end or pass another --out") from None
    return handle


def check_output_dir(path: Path) -> None:
    """Refuse, in one line and before anything starts, an output directory that a run could not
    claim: a file, not creatable, not writable, or held by another run."""
    _make_dir(path)
    handle = _lock(path)
    fcntl.flock(handle, fcntl.LOCK_UN)
    handle.close()


class OutputDir:
    """A claimed run output directory, as a context: created, locked, the previous run's outputs
    removed on entry; unlocked on exit."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._handle: IO[str] | None = None

    def __enter__(self) -> OutputDir:
        _make_dir(self.path)
        self._handle = _lock(self.path)
        try:
            self._handle.seek(0)
            self._handle.truncate()
            self._handle.write(f"{os.getpid()}\n")
            self._handle.flush()
            for name in RUN_OUTPUTS:
                old = self.path / name
                if old.is_dir() and not old.is_symlink():
                    shutil.rmtree(old)
                else:
                    old.unlink(missing_ok=True)
        except OSError as exc:
            self.__exit__(None, None, None)
            raise OutputError(f"cannot clear the previous run's files in {self.path}: {exc.strerror or exc}") from exc
        try:
            with open(self.path / RESERVE_FILE, "wb") as handle:
                handle.write(bytes(RESERVE_BYTES))
        except OSError as exc:
            self.__exit__(None, None, None)
            reason = (f"less than {RESERVE_BYTES // 1024} kB free" if exc.errno == errno.ENOSPC
                      else exc.strerror or str(exc))
            raise OutputError(f"cannot start a run in {self.path}: {reason}") from exc
        return self

    def release_reserve(self) -> None:
        """Give back the reserved space (before the summary files are written)."""
        (self.path / RESERVE_FILE).unlink(missing_ok=True)

    def __exit__(self, *exc_info: object) -> None:
        self.release_reserve()
        if self._handle is not None:
            fcntl.flock(self._handle, fcntl.LOCK_UN)
            self._handle.close()
            self._handle = None
