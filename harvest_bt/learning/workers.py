"""Episodes on Ray workers: the pool behind ``eval --workers N`` and ``collect --workers N``.

Each episode is one Ray task (one CPU) that runs the same code as the in-process path on a
:class:`~harvest_bt.session.Session` shipped to the workers once (``ray.put``); a worker process keeps
the sessions it has seen and what they loaded (a checkpoint's policy: once per worker, not once per
episode) in :data:`_WORKER_CACHE`. A worker process that dies has its task run again on another
(Ray's task retries, :data:`TASK_RETRIES`); the caller receives each task's value exactly once.
``workers`` local CPUs on a fresh ``ray.init()``, or an existing cluster through ``address``
(``RAY_ADDRESS``), whose nodes must have harvest-bt installed. Ray is imported only here, and only
when a pool is opened: ``--workers 1`` runs without it (docs/design.md §13).
"""

from __future__ import annotations

import logging
import os
import socket
import uuid
from collections.abc import Callable, Sequence
from typing import Any

#: how the user gets Ray (the README's set-up installs it)
RAY_INSTALL = "pip install 'harvest-bt[ray]' (scripts/setup.sh installs it)"
#: times Ray runs a task again after its worker process died
TASK_RETRIES = 3
#: seconds to wait for a cluster's address to answer before saying it cannot be reached
CONNECT_TIMEOUT_S = 5.0

#: per worker process: session token -> {"session": Session, ...what the task function keeps}
_WORKER_CACHE: dict[str, dict[str, Any]] = {}


class WorkersError(RuntimeError):
    """Ray is missing or the cluster cannot be reached (one line; the CLI exits 2)."""


class TaskLost(RuntimeError):
    """A task whose worker died more often than :data:`TASK_RETRIES`, or that was cancelled."""


def import_ray(workers: int | None = None):
    """The ``ray`` module, or a one-line :class:`WorkersError` saying how to install it."""
    try:
        import ray
    except ImportError:
        what = f"--workers {workers}" if workers else "--address"
        raise WorkersError(f"{what} needs Ray, which is not installed: {RAY_INSTALL}") from None
    return ray


def _check_reachable(address: str) -> None:
    """A TCP connection to ``host:port`` (``ray://`` stripped), so a wrong address is one line at once
    instead of Ray's minutes of reconnecting; ``auto`` is left to Ray."""
    if address == "auto":
        return
    hostport = address.split("://", 1)[-1]
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit():
        raise WorkersError(f"--address {address!r}: give HOST:PORT of the cluster's head (e.g. 127.0.0.1:6379) or 'auto'")
    try:
        with socket.create_connection((host.strip("[]") or "127.0.0.1", int(port)), timeout=CONNECT_TIMEOUT_S):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise WorkersError(f"cannot reach the Ray cluster at {address}: {reason}") from None


def _run_task(token: str, session_box: list, fn: Callable[[dict[str, Any], Any], Any], job: Any) -> Any:
    """In a worker process: ``fn(cache, job)``, ``cache`` this process's entry of the session
    ``token`` (``cache["session"]`` fetched from the object store the first time only)."""
    os.environ.setdefault("MUJOCO_GL", "egl")  # as the CLI does, before anything imports mujoco
    cache = _WORKER_CACHE.get(token)
    if cache is None:
        import ray

        cache = _WORKER_CACHE[token] = {"session": ray.get(session_box[0])}
    return fn(cache, job)


class WorkerPool:
    """Ray opened for a run of tasks; use as a context manager (Ray is shut down after, if this
    pool started it). ``slots``: how many tasks run at once."""

    def __init__(self, workers: int | None = None, address: str | None = None) -> None:
        self.address = address or os.environ.get("RAY_ADDRESS") or None
        if workers is not None and workers < 1:
            raise WorkersError(f"--workers must be ≥ 1, got {workers}")
        self.ray = import_ray(workers)
        self.workers = workers
        self.slots = 0
        self._started = False
        self._remote = None

    def __enter__(self) -> WorkerPool:
        ray = self.ray
        options = {"include_dashboard": False, "logging_level": logging.WARNING, "log_to_driver": False}
        if self.address:
            _check_reachable(self.address)
            try:
                ray.init(address=self.address, **options)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                raise WorkersError(f"cannot reach the Ray cluster at {self.address}: {str(exc).splitlines()[0]}") from None
            cluster_cpus = int(ray.cluster_resources().get("CPU", 1))
            self.slots = self.workers or cluster_cpus
        else:
            ray.init(num_cpus=self.workers or 1, **options)
            self.slots = self.workers or 1
        self._started = True
        self._remote = ray.remote(num_cpus=1, max_retries=TASK_RETRIES)(_run_task)
        return self

    def __exit__(self, *exc_info: Any) -> None:
        if self._started:
            self.ray.shutdown()
            self._started = False

    def share(self, session: Any) -> tuple[str, list]:
        """Put ``session`` into the object store once: a (token, box) pair for :meth:`submit`."""
        return uuid.uuid4().hex, [self.ray.put(session)]

    def submit(self, shared: tuple[str, list], fn: Callable[[dict[str, Any], Any], Any], job: Any):
        """Run ``fn(cache, job)`` on a worker; returns the task's reference. ``fn`` must be a
        module-level function (workers import it by name)."""
        token, box = shared
        return self._remote.remote(token, box, fn, job)

    def wait(self, refs: Sequence[Any], timeout: float | None = None) -> list[Any]:
        """The references among ``refs`` that are done (at least one, unless ``timeout`` passes)."""
        ready, _ = self.ray.wait(list(refs), num_returns=1, timeout=timeout)
        return ready

    def result(self, ref: Any) -> Any:
        """A done task's value; :class:`TaskLost` if its workers kept dying or it was cancelled; what
        the task raised otherwise."""
        ray = self.ray
        try:
            return ray.get(ref)
        except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError,
                ray.exceptions.TaskCancelledError) as exc:
            raise TaskLost(str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__) from None
        except ray.exceptions.RayTaskError as exc:
            raise exc.as_instanceof_cause() from None

    def cancel(self, refs: Sequence[Any], force: bool = False) -> None:
        """Drop queued tasks; ``force`` also kills the worker processes of running ones (on an
        interrupt; otherwise a running task finishes, its worker and what it loaded kept)."""
        for ref in refs:
            try:
                self.ray.cancel(ref, force=force)
            except Exception:  # noqa: BLE001 (a task that has just finished cannot be cancelled)
                pass
