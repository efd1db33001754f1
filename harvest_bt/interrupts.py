"""Ctrl-C, SIGTERM and SIGHUP as one exception, so every long command ends the same way: the arm
stopped, what was done written, one line, exit 128 + the signal's number (130 for Ctrl-C, 143 for
SIGTERM).

:func:`sigterm_as_interrupt` makes SIGTERM (and SIGHUP) raise :class:`Interrupted`, a
KeyboardInterrupt that remembers its signal; :func:`interrupts_deferred` holds all three while
something must not be cut in half (an episode being written, a run's dumps) and raises after it.
:func:`stop_requests` is for a loop that can stop at a safe point (the tree between two ticks): the
first signal is only recorded, a second one raises at once. All do nothing off the main thread
(signal handlers can only be set there).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator


class Interrupted(KeyboardInterrupt):
    """A KeyboardInterrupt raised for signal ``signum``."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"signal {signum}")
        self.signum = int(signum)


def signal_number(exc: BaseException) -> int:
    """The signal behind a KeyboardInterrupt (Python's own Ctrl-C carries none: SIGINT)."""
    return getattr(exc, "signum", int(signal.SIGINT))


def signal_name(signum: int) -> str:
    """``SIGINT``, ``SIGTERM``, … (the number when the platform has no name for it)."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def exit_status(exc: BaseException) -> int:
    """The shell's exit status for an interrupt: 128 + the signal number."""
    return 128 + signal_number(exc)


def _signals(*names: str) -> list[signal.Signals]:
    return [getattr(signal, n) for n in names if hasattr(signal, n)]


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM (and SIGHUP) raise :class:`Interrupted` inside, as Ctrl-C raises KeyboardInterrupt."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise Interrupted(signum)

    old = {sig: signal.signal(sig, handler) for sig in _signals("SIGTERM", "SIGHUP")}
    try:
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)


@contextlib.contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Hold Ctrl-C/SIGTERM/SIGHUP inside, then raise :class:`Interrupted` for the first one after it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []

    def handler(signum, frame):
        caught.append(signum)

    old = {sig: signal.signal(sig, handler) for sig in _signals("SIGINT", "SIGTERM", "SIGHUP")}
    try:
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
    if caught:
        raise Interrupted(caught[0])


@contextlib.contextmanager
def stop_requests() -> Iterator[list[int]]:
    """The signals (Ctrl-C, SIGTERM, SIGHUP) received inside: the caller checks the list at its safe
    points and stops; a second signal raises :class:`Interrupted` at once (a loop that hangs)."""
    caught: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield caught
        return

    def handler(signum, frame):
        caught.append(signum)
        if len(caught) > 1:
            raise Interrupted(caught[0])

    old = {sig: signal.signal(sig, handler) for sig in _signals("SIGINT", "SIGTERM", "SIGHUP")}
    try:
        yield caught
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
