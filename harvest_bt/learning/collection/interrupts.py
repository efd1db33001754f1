"""Ctrl-C and SIGTERM while collecting: the dataset is finalized, only the episode in progress is lost.

:func:`sigterm_as_interrupt` makes SIGTERM (and SIGHUP) a KeyboardInterrupt for the whole collection;
:func:`interrupts_deferred` holds them while an episode is written and raises after it. Both do
nothing off the main thread (signal handlers can only be set there). :func:`quiet_video_encoder`
keeps the AV1 encoder to errors while the episodes are encoded.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Iterator


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM (and SIGHUP) raise KeyboardInterrupt while collecting, so the dataset gets finalized."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    old = {}
    for sig in (signal.SIGTERM, getattr(signal, "SIGHUP", None)):
        if sig is not None:
            old[sig] = signal.signal(sig, handler)
    try:
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)


@contextlib.contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Hold Ctrl-C/SIGTERM while an episode is written, then raise KeyboardInterrupt after it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []

    def handler(signum, frame):
        caught.append(signum)

    sigs = [signal.SIGINT, signal.SIGTERM] + ([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])
    old = {sig: signal.signal(sig, handler) for sig in sigs}
    try:
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
    if caught:
        raise KeyboardInterrupt(f"signal {caught[0]}")


@contextlib.contextmanager
def quiet_video_encoder() -> Iterator[None]:
    """``SVT_LOG=1`` (errors only) while inside, unless it is set already: the AV1 encoder prints its
    banner for every episode otherwise. The environment is restored on the way out."""
    if "SVT_LOG" in os.environ:
        yield
        return
    os.environ["SVT_LOG"] = "1"
    try:
        yield
    finally:
        os.environ.pop("SVT_LOG", None)
