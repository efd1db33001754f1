"""Running a built tree: driver injection, the tick loop, and halting cleanly on a fault.

Whoever watches a run (the tick recorder, a progress display) is a post-tick handler
(``on_tick``), and nothing replaces a node's methods. The loop ticks the root itself
(``tick_once``) rather than through :meth:`py_trees.trees.BehaviourTree.tick`, whose per-tick pass of
its visitors over every node costs more than the rest of the framework: on the 41-node harvest tree
52 µs per tick against 31 µs (bare py_trees: 29 µs; ``benchmarks/bench_tick.py``). An
exception raised inside a node's ``setup``/``initialise``/``update``/``terminate`` becomes a
:class:`NodeExecutionError` naming the tree, the node path and the phase (as BehaviorTree.CPP's
NodeExecutionError does): the node is found from the exception's traceback — the innermost frame
that is one of those methods of a tree node. Before the run returns, every running node gets
``terminate`` (``root.stop``) and every driver is told to stop, so the arm ends at rest; the same
happens on Ctrl-C, SIGTERM or SIGHUP: the tick under way is finished (and recorded), the tree halted
between two ticks, and the result names the signal; a second signal stops it inside the tick.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import py_trees

from harvest_bt.interfaces import Drivers
from harvest_bt.interrupts import interrupts_deferred, signal_number, stop_requests

log = logging.getLogger("harvest_bt")

#: The node methods a fault is attributed to.
PHASES = ("setup", "initialise", "update", "terminate")


class NodeExecutionError(RuntimeError):
    """An exception raised inside a node while the tree ran."""

    def __init__(self, tree: str, path: str, phase: str, error: BaseException) -> None:
        self.tree, self.path, self.phase, self.error = tree, path, phase, error
        super().__init__(f"tree '{tree}': node '{path}' raised in {phase}: {type(error).__name__}: {error}")


def node_path(node: py_trees.behaviour.Behaviour) -> str:
    """The node's path in its tree (``hbt.path`` from the loader), else its name."""
    meta = getattr(node, "hbt", None)
    return meta.path if meta is not None else node.name


def raising_node(error: BaseException, nodes: set[int]) -> tuple[py_trees.behaviour.Behaviour, str] | None:
    """The node of the tree (``nodes``: their ids) whose :data:`PHASES` method raised ``error``, and
    the phase: the innermost such frame of the traceback; None when no node method is on it."""
    found = None
    tb = error.__traceback__
    while tb is not None:
        frame = tb.tb_frame
        owner = frame.f_locals.get("self")
        if frame.f_code.co_name in PHASES and id(owner) in nodes:
            found = (owner, frame.f_code.co_name)
        tb = tb.tb_next
    return found


def attribute(error: Exception, tree_name: str, root: py_trees.behaviour.Behaviour,
              phase: str = "tick") -> NodeExecutionError:
    """``error`` as a :class:`NodeExecutionError` at the node that raised it (the root when none is
    on the traceback, with ``phase``)."""
    if isinstance(error, NodeExecutionError):
        return error
    hit = raising_node(error, {id(n) for n in root.iterate()})
    node, where = hit if hit is not None else (root, phase)
    wrapped = NodeExecutionError(tree_name, node_path(node), where, error)
    wrapped.__cause__ = error
    return wrapped


@dataclass
class RunResult:
    """How a run ended."""

    status: py_trees.common.Status
    ticks: int
    error: NodeExecutionError | None = None
    stopped_by_limit: bool = False
    interrupted: int | None = None  # the signal that stopped the run (Ctrl-C: SIGINT)


class TreeRunner:
    """Ticks ``root`` until it stops RUNNING (or ``max_ticks``).

    ``on_tick(tick_index, root)`` runs after every completed tick (the post-tick handler: the
    recorder, progress display).
    """

    def __init__(self, root: py_trees.behaviour.Behaviour, drivers: Drivers, tree_name: str,
                 on_tick: Callable[[int, py_trees.behaviour.Behaviour], None] | None = None) -> None:
        self.root, self.drivers, self.tree_name, self.on_tick = root, drivers, tree_name, on_tick

    def setup(self) -> None:
        """Inject the drivers into every node (py_trees ``setup(**kwargs)``)."""
        for node in self.root.iterate():
            try:
                node.setup(drivers=self.drivers)
            except Exception as exc:
                raise attribute(exc, self.tree_name, self.root, "setup") from exc

    def run(self, max_ticks: int = 100_000) -> RunResult:
        """Set up, tick to completion; on a node fault halt the tree and stop the drivers."""
        try:
            self.setup()
        except NodeExecutionError as err:
            self.drivers.stop_all()
            return RunResult(py_trees.common.Status.INVALID, 0, error=err)
        with stop_requests() as signals:
            return self._loop(max_ticks, signals)

    def _loop(self, max_ticks: int, signals: list[int]) -> RunResult:
        """The tick loop; a signal in ``signals`` stops it between two ticks."""
        ticks = 0
        status = py_trees.common.Status.INVALID
        try:
            while ticks < max_ticks:
                if signals:
                    with interrupts_deferred():
                        self.halt()
                    return RunResult(status, ticks, interrupted=signals[0])
                self.root.tick_once()
                ticks += 1
                status = self.root.status
                if self.on_tick is not None:
                    self.on_tick(ticks, self.root)
                if status != py_trees.common.Status.RUNNING:
                    return RunResult(status, ticks)
            self.halt()
            return RunResult(status, ticks, stopped_by_limit=True)
        except Exception as exc:
            err = attribute(exc, self.tree_name, self.root)
            log.error("%s", err)
            self.halt()
            return RunResult(py_trees.common.Status.FAILURE, ticks, error=err)
        except KeyboardInterrupt as exc:  # raised inside a tick (a second signal, an on_tick hook)
            with interrupts_deferred():
                self.halt()
            return RunResult(status, ticks, interrupted=signal_number(exc))

    def halt(self) -> None:
        """Terminate every running node, then stop every driver (the safe state)."""
        try:
            self.root.stop(py_trees.common.Status.INVALID)
        except Exception as exc:  # a terminate that raises must not skip the drivers
            log.error("while halting: %s", attribute(exc, self.tree_name, self.root, "terminate"))
        self.drivers.stop_all()
