"""One run of a named tree on a driver profile, with its dumps (the `harvest-bt run` command).

Writes into the output directory: ``ticks.jsonl`` (per tick: every node's status, blackboard writes
and their writers), ``tree.svg``, ``attempts.json``, ``summary.json``, a self-contained
``replay.html``, ``trace.npz`` (per control step, see :mod:`harvest_bt.trace`) and
``overlays/query_NNNN.png`` (what perception and tracking saw at each policy query). The files are
written even when the run ends in a fault or is interrupted (Ctrl-C, SIGTERM, SIGHUP: the tree is
halted and the drivers stopped first, and a second signal waits until the dumps are written), so
nothing is lost.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import py_trees

from harvest_bt import blackboard as bbk
from harvest_bt.attempt_record import attempt_record
from harvest_bt.metrics import summarise
from harvest_bt.outputs import OutputDir, OutputError, npz_bytes, write_atomic, write_failure
from harvest_bt.interfaces import Drivers
from harvest_bt.interrupts import Interrupted, interrupts_deferred, signal_name
from harvest_bt.runtime import NodeExecutionError, RunResult, TreeRunner, node_path
from harvest_bt.trace import TraceRecorder
from harvest_bt.tree.loader import TreeLibrary
from harvest_bt.viz.dot import GraphvizMissing, render, to_dot
from harvest_bt.viz.overlay import draw_overlay, save_png
from harvest_bt.viz.recorder import TickRecorder, tree_structure
from harvest_bt.viz.replay import write_replay_html

log = logging.getLogger("harvest_bt")


@dataclass
class RunReport:
    """What a run produced."""

    tree: str
    result: RunResult
    attempts: list[dict[str, Any]]
    summary: dict[str, Any]
    end_reason: str | None
    sim_time_s: float
    wall_time_s: float
    files: dict[str, Path] = field(default_factory=dict)
    write_errors: list[str] = field(default_factory=list)  # dumps that could not be written, one line each

    @property
    def error(self) -> NodeExecutionError | None:
        return self.result.error


class RunInterrupted(Interrupted):
    """The run was stopped by a signal (the tree halted, the drivers stopped, the dumps written);
    ``report`` is what it did. A KeyboardInterrupt, so a caller that does not catch it stops as on Ctrl-C."""

    def __init__(self, report: RunReport) -> None:
        super().__init__(report.result.interrupted)
        self.report = report


def fresh_blackboard() -> None:
    """Clear py_trees' process-wide blackboard so one run never sees another's keys."""
    py_trees.blackboard.Blackboard.clear()
    py_trees.blackboard.Blackboard.disable_activity_stream()


def run_tree(library: TreeLibrary, name: str, drivers: Drivers, out_dir: Path | None = None,
             overrides: dict[str, Any] | None = None, max_ticks: int = 200_000,
             on_attempt: Callable[[dict[str, Any]], None] | None = None,
             on_tick: Callable[[int, float], None] | None = None) -> RunReport:
    """Build ``name`` with ``overrides``, tick it on ``drivers`` to the end, and write the dumps.

    ``out_dir`` is claimed for the run (:class:`~harvest_bt.outputs.OutputDir`: a second writer is
    refused with :class:`~harvest_bt.outputs.OutputError`, the previous run's files are removed). A
    file that cannot be written does not stop the run: the others are written and the failures are
    in ``report.write_errors``. A signal (Ctrl-C, SIGTERM, SIGHUP) stops the tree between two ticks;
    the dumps are written and :class:`RunInterrupted` (a KeyboardInterrupt holding the report) is
    raised. ``on_attempt(record)`` is called as each attempt is recorded, ``on_tick(tick, clock_s)``
    after every tick (progress display)."""
    fresh_blackboard()
    root = library.build(name, overrides=overrides)
    if out_dir is None:
        report = _run(root, name, drivers, None, max_ticks, on_attempt, on_tick)
    else:
        with OutputDir(out_dir) as claim:
            report = _run(root, name, drivers, claim, max_ticks, on_attempt, on_tick)
    if report.result.interrupted is not None:
        raise RunInterrupted(report)
    return report


def _run(root: py_trees.behaviour.Behaviour, name: str, drivers: Drivers, claim: OutputDir | None, max_ticks: int,
         on_attempt: Callable[[dict[str, Any]], None] | None,
         on_tick: Callable[[int, float], None] | None) -> RunReport:
    """:func:`run_tree` on a built tree and a claimed (or no) output directory."""
    out_dir = claim.path if claim is not None else None
    recorder = TickRecorder(root, out_dir / "ticks.jsonl" if out_dir else None)
    reader = py_trees.blackboard.Client(name="harvest-bt-run")
    for key in (bbk.ATTEMPTS, bbk.END_REASON, bbk.ATTEMPT_INDEX, bbk.SOURCE_ID, bbk.PHI, bbk.P_SELECTED, bbk.T_START):
        reader.register_key(key=key, access=py_trees.common.Access.READ)

    def read(key: str, default: Any = None) -> Any:
        return reader.get(key) if reader.exists(key) else default
    trace = (TraceRecorder(drivers) if out_dir is not None and drivers.motion is not None and drivers.arm is not None
             else None)
    if trace is not None:
        drivers.motion.step_observers.append(trace)
    overlays = _OverlayWriter(out_dir / "overlays") if out_dir is not None else None
    seen = 0

    def attempts() -> list[dict[str, Any]]:
        return list(reader.get(bbk.ATTEMPTS)) if reader.exists(bbk.ATTEMPTS) else []

    def after_tick(tick: int, tree_root: py_trees.behaviour.Behaviour) -> None:
        nonlocal seen
        record = recorder.record(tick, float(drivers.clock.now()))
        if overlays is not None:
            written = {a["key"] for a in record["activity"]}
            if bbk.E_T in written:
                overlays.write(tick, "query")
            elif bbk.FRAME in written:
                overlays.write(tick, "frame")
        if on_tick is not None:
            on_tick(tick, float(drivers.clock.now()))
        if on_attempt is not None:
            done = attempts()
            for record in done[seen:]:
                on_attempt(record)
            seen = len(done)

    t0_wall, t0_sim = time.perf_counter(), float(drivers.clock.now())
    late: list[int] = []  # a signal that came while the dumps were being written
    try:
        result = TreeRunner(root, drivers, name, on_tick=after_tick).run(max_ticks=max_ticks)
    finally:
        try:
            with interrupts_deferred():
                recorder.close()
                if trace is not None:
                    drivers.motion.step_observers.remove(trace)
        except Interrupted as exc:
            late.append(exc.signum)
    wall = time.perf_counter() - t0_wall
    done = attempts()
    if result.error is not None and read(bbk.T_START) is not None and int(read(bbk.ATTEMPT_INDEX, 0)) > len(done):
        # a fault halted the tree mid-attempt: the attempt is a failure whose reason is the fault
        record = attempt_record(read, float(drivers.clock.now()), "failure", None, drivers.referee)
        record["failure_reason"] = f"fault: {result.error}"
        done.append(record)
    end_reason = reader.get(bbk.END_REASON) if reader.exists(bbk.END_REASON) else None
    if result.error is not None:
        end_reason = f"fault: {result.error}"
    elif result.interrupted is not None:
        end_reason = f"interrupted by {signal_name(result.interrupted)}"
    elif result.stopped_by_limit:
        end_reason = f"tick limit of {max_ticks} reached"
    elif end_reason is None and result.status == py_trees.common.Status.FAILURE:
        end_reason = _failure_reason(root)
    summary = summarise(done)
    if drivers.referee is not None:
        summary["fruits_left"] = sorted(drivers.referee.fruits_left())
    report = RunReport(tree=name, result=result, attempts=done, summary=summary, end_reason=end_reason,
                       sim_time_s=float(drivers.clock.now()) - t0_sim, wall_time_s=wall)
    report.write_errors = [e for e in (recorder.write_error, overlays.write_error if overlays else None) if e]
    if out_dir is not None:
        try:
            with interrupts_deferred():
                claim.release_reserve()  # the summary files fit even when the streams filled the disk
                report.files = _write_outputs(out_dir, root, recorder, report, drivers, trace)
        except Interrupted as exc:  # the dumps are complete; the run still reports the signal
            late.append(exc.signum)
    if late and result.interrupted is None:
        result.interrupted = late[0]
    return report


def _failure_reason(root: py_trees.behaviour.Behaviour) -> str:
    """Why a tree ended in FAILURE without an end reason: its deepest failed node and what it said."""
    failed = [n for n in root.iterate() if n.status == py_trees.common.Status.FAILURE]
    deepest = max(failed, key=lambda n: len(node_path(n).split("/")), default=root)
    said = f": {deepest.feedback_message}" if deepest.feedback_message else ""
    return f"the tree failed at {node_path(deepest)}{said}"


class _OverlayWriter:
    """Draws the perception/target overlay from the blackboard (a reader only): ``query_NNNN.png`` at
    each policy query, ``frame_NNNN.png`` for any other frame captured (a scan that selects a
    target, a rescan, every frame of a look-only tree)."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self.bb = py_trees.blackboard.Client(name="harvest-bt-overlays")
        for key in (bbk.FRAME, bbk.DETECTIONS, bbk.CANDIDATES, bbk.P_HAT, bbk.MASK, bbk.MASK_POSE, bbk.VALID,
                    bbk.CONFIDENCE, bbk.N_LOST, bbk.SOURCE_ID):
            self.bb.register_key(key=key, access=py_trees.common.Access.READ)
        self.counts: dict[str, int] = {}
        self.write_error: str | None = None

    def read(self, key: str, default: Any = None) -> Any:
        return self.bb.get(key) if self.bb.exists(key) else default

    def write(self, tick: int, kind: str) -> None:
        frame = self.read(bbk.FRAME)
        if frame is None or self.write_error is not None:
            return
        n = self.counts[kind] = self.counts.get(kind, 0) + 1
        path = self.directory / f"{kind}_{n:04d}.png"
        image = draw_overlay(frame, self.read(bbk.DETECTIONS, []), self.read(bbk.CANDIDATES, []),
                             bbk.read_target(self), caption=f"{kind} {n}, tick {tick}, t={frame.stamp:.2f} s")
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            save_png(path, image)
        except OSError as exc:  # the run goes on without overlays; the failure is reported
            path.unlink(missing_ok=True)
            self.write_error = f"{write_failure(exc, path)} (at tick {tick}; no overlays after it)"


def _write_outputs(out_dir: Path, root: py_trees.behaviour.Behaviour, recorder: TickRecorder,
                   report: RunReport, drivers: Drivers, trace: TraceRecorder | None) -> dict[str, Path]:
    """The end-of-run dumps, the small ones first, each whole or absent; a file that cannot be
    written is added to ``report.write_errors`` and the others are still written."""
    files = {"ticks": out_dir / "ticks.jsonl"} if recorder.write_error is None else {}
    summary = dict(report.summary, tree=report.tree, status=report.result.status.name, ticks=report.result.ticks,
                   end_reason=report.end_reason, sim_time_s=round(report.sim_time_s, 3),
                   wall_time_s=round(report.wall_time_s, 3), drivers=drivers.describe())

    def attempt(key: str, path: Path, write: Callable[[Path], None]) -> None:
        try:
            write(path)
            files[key] = path
        except OutputError as err:
            report.write_errors.append(str(err))

    attempt("attempts", out_dir / "attempts.json", lambda p: write_atomic(p, json.dumps(report.attempts, indent=1)))
    attempt("summary", out_dir / "summary.json", lambda p: write_atomic(p, json.dumps(summary, indent=1)))
    if trace is not None:
        attempt("trace", out_dir / "trace.npz", lambda p: write_atomic(p, npz_bytes(trace.arrays())))
    svg = None
    try:
        svg = render(to_dot(root, title=report.tree), "svg").decode()
        attempt("tree_svg", out_dir / "tree.svg", lambda p: write_atomic(p, svg))
    except GraphvizMissing as exc:
        log.warning("%s; tree.svg not written, replay.html shows the tree as a list", exc)
    attempt("replay", out_dir / "replay.html", lambda p: write_replay_html(
        p, tree_structure(root), recorder.records, title=f"harvest-bt: {report.tree}", svg=svg))
    if (out_dir / "overlays").is_dir():
        files["overlays"] = out_dir / "overlays"
    return files
