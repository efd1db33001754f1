"""Running a built tree: driver injection, tick loop, and halting cleanly on a fault.

An exception inside any node is re-raised as :class:`NodeExecutionError` naming the tree and the node
path (as BehaviorTree.CPP's NodeExecutionError does); before it propagates, every running node gets
``terminate`` (``root.stop``) and every driver is told to stop, so the arm ends at rest.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any

import py_trees

log = logging.getLogger("harvest_bt")


@dataclass
class Drivers:
    """The backends a profile selected; leaves reach them through ``setup(drivers=...)``."""

    clock: Any
    camera: Any = None
    arm: Any = None
    gripper: Any = None
    detector: Any = None
    policy: Any = None
    motion: Any = None
    referee: Any = None
    extras: dict[str, Any] = field(default_factory=dict)

    STOP_ORDER = ("motion", "arm", "gripper", "camera")

    def stop_all(self) -> list[str]:
        """Stop motion first, then the arm, gripper and camera; returns the problems met (logged)."""
        problems = []
        for name in self.STOP_ORDER:
            driver = getattr(self, name)
            stop = getattr(driver, "stop", None)
            if stop is None:
                continue
            try:
                stop()
            except Exception as exc:  # a failing stop must not prevent the others
                problems.append(f"{name}.stop() failed: {exc}")
                log.error("%s.stop() failed: %s", name, exc)
        return problems

    def describe(self) -> dict[str, str]:
        """Backend class per driver slot, for run summaries."""
        out = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name != "extras" and value is not None:
                out[f.name] = type(value).__name__
        return out


class NodeExecutionError(RuntimeError):
    """An exception raised inside a node while the tree ran."""

    def __init__(self, tree: str, path: str, phase: str, error: BaseException) -> None:
        self.tree, self.path, self.phase, self.error = tree, path, phase, error
        super().__init__(f"tree '{tree}': node '{path}' raised in {phase}: {type(error).__name__}: {error}")


def _node_path(node: py_trees.behaviour.Behaviour) -> str:
    meta = getattr(node, "hbt", None)
    return meta.path if meta is not None else node.name


def guard_exceptions(root: py_trees.behaviour.Behaviour, tree_name: str) -> None:
    """Wrap every node's initialise/update/terminate so a raise names the tree and node path."""
    for node in root.iterate():
        for phase in ("initialise", "update", "terminate"):
            method = getattr(node, phase)
            if getattr(method, "_hbt_guarded", False):
                continue
            setattr(node, phase, _guarded(method, tree_name, node, phase))


def _guarded(method: Callable, tree_name: str, node: py_trees.behaviour.Behaviour, phase: str) -> Callable:
    @functools.wraps(method)
    def call(*args: Any, **kwargs: Any) -> Any:
        try:
            return method(*args, **kwargs)
        except NodeExecutionError:
            raise
        except Exception as exc:
            raise NodeExecutionError(tree_name, _node_path(node), phase, exc) from exc

    call._hbt_guarded = True  # type: ignore[attr-defined]
    return call


@dataclass
class RunResult:
    """How a run ended."""

    status: py_trees.common.Status
    ticks: int
    error: NodeExecutionError | None = None
    stopped_by_limit: bool = False


class TreeRunner:
    """Ticks ``root`` until it stops RUNNING (or ``max_ticks``), recording each tick if asked.

    ``on_tick(tick_index, root)`` runs after every tick (the recorder, progress display).
    """

    def __init__(self, root: py_trees.behaviour.Behaviour, drivers: Drivers, tree_name: str,
                 on_tick: Callable[[int, py_trees.behaviour.Behaviour], None] | None = None) -> None:
        self.root, self.drivers, self.tree_name, self.on_tick = root, drivers, tree_name, on_tick
        guard_exceptions(root, tree_name)

    def setup(self) -> None:
        """Inject the drivers into every node (py_trees ``setup(**kwargs)``)."""
        for node in self.root.iterate():
            try:
                node.setup(drivers=self.drivers)
            except Exception as exc:
                raise NodeExecutionError(self.tree_name, _node_path(node), "setup", exc) from exc

    def run(self, max_ticks: int = 100_000) -> RunResult:
        """Set up, tick to completion; on a node fault halt the tree and stop the drivers."""
        try:
            self.setup()
        except NodeExecutionError as err:
            self.drivers.stop_all()
            return RunResult(py_trees.common.Status.INVALID, 0, error=err)
        ticks = 0
        status = py_trees.common.Status.INVALID
        try:
            while ticks < max_ticks:
                self.root.tick_once()
                ticks += 1
                status = self.root.status
                if self.on_tick is not None:
                    self.on_tick(ticks, self.root)
                if status != py_trees.common.Status.RUNNING:
                    return RunResult(status, ticks)
            self.halt()
            return RunResult(status, ticks, stopped_by_limit=True)
        except NodeExecutionError as err:
            log.error("%s", err)
            self.halt()
            return RunResult(py_trees.common.Status.FAILURE, ticks, error=err)

    def halt(self) -> None:
        """Terminate every running node, then stop every driver (the safe state)."""
        try:
            self.root.stop(py_trees.common.Status.INVALID)
        except NodeExecutionError as err:  # a terminate that raises must not skip the drivers
            log.error("while halting: %s", err)
        self.drivers.stop_all()
