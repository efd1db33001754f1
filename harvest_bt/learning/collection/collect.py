"""Demonstration collection: the scripted demonstrator on varied sim layouts, into a LeRobotDataset (v3).

``collect(out_dir, episodes)`` makes ``episodes`` demonstrations (the paper's 100). Try ``i`` = 0, 1, …
builds the sim profile on a layout generated from a seed derived from ``(seed, i)`` (never one of the
four evaluation presets: the paper rehangs the fruit between layouts) — its generator arguments drawn
by that seed from a canopy distribution (:mod:`harvest_bt.drivers.sim.canopies`: ``layouts: mixed``,
the default, the range the four evaluation layouts span; ``occluded``, every fruit behind 2–4 front
leaves), or with ``fixed`` the generator's defaults for every try (6 fruits, leaf density 0.35, no
clusters) — runs the ``harvest`` tree with
``max_attempts: 1`` — one attempt on the fruit the scheduler picks, e_t from the same detector →
candidates → scheduler → persistence pipeline as at deployment — and records one frame per executed
policy action (:class:`~.recorder.DemoRecorder`). The attempt becomes one LeRobot episode only when
the referee scores it a success; failed demos are dropped and counted with their reasons. With
``attempts: N`` > 1 the tree goes on to N attempts on the same canopy, as at deployment, and every
successful attempt is an episode of its own (frames split by the attempt's start and end on the run
clock): demonstrations that start where later attempts do — other fruit gone, leaves pushed about.
All episodes of the last try are kept, so a dataset can pass ``episodes`` by up to N − 1. Tries go on
until ``episodes`` are kept (or ``max_tries`` tries were made).

Recovery demonstrations (``learner=CKPT``, ``harvest-bt collect --learner``): each try's attempt is
driven by the learned policy for its first ``h`` executed actions, ``h`` drawn per try from
``handover`` (seeded by the try), and by the demonstrator from there (:class:`~.handover.HandoverPolicy`);
the episode kept is the demonstrator's part alone, frames ``h`` onward, when the attempt succeeds.
With ``attempts: N`` > 1 every attempt is handed over, each at its own step ``h`` drawn from
``handover`` (seeded by the try and the attempt, :func:`handover_step`), counted from that attempt's
start: recovery demonstrations from the states the learner reaches on later attempts, where the
shipped policy fails most.
Such a dataset is trained on together with ordinary demonstrations (``harvest-bt merge-datasets``).
Offset recovery demonstrations (``offset=(min, max)``, ``harvest-bt collect --offset``): the same, with
the scripted demonstrator aiming a distance drawn per try from ``offset`` (m) off the approach line
as the learner (:class:`~.handover.OffsetDemonstrator`): the correction back onto the line that a
learned policy which drifted sideways needs, and that ordinary demonstrations never show.

Teleoperated demonstrations (``teleop={type: ..., config: ..., mapping: ...}``, ``harvest-bt collect
--teleop TYPE``): a LeRobot teleoperator gives every executed action of the policy phase in place of
the demonstrator's, through the mapping of :mod:`.teleop` (a leader arm's joints, or a gamepad's
deltas); the tree, e_t and the recording are those of a scripted collection. One process: no workers.

Files in ``out_dir`` besides the dataset (LeRobot ignores them; :mod:`.dataset` writes them):

- ``collect_config.json``: what the collection was made with (seed, tree, profile, overrides,
  image shape, the demonstrator's options); a resume with other settings is refused, so a dataset
  is one collection.
- ``collect_log.jsonl``: one line per attempt (one per try with ``attempts: 1``; else with ``attempt``,
  1…N): seed, layout, the canopy's ``layout_params`` and ``fruits``, kept or dropped and why, fruit, φ,
  frames, the try's wall time; for recovery demonstrations also the handover step, the learner's executed steps and, for a
  dropped try, whether it failed before the handover (the learner's doing) or after it.
- ``collect_checkpoint.json``: the state after the last ``finalize()`` (episodes, frames, the next
  try, ``info.json``/``stats.json`` and the file list). LeRobot only writes the parquet footers in
  ``finalize()``, so collection finalizes and re-opens (``LeRobotDataset.resume``) every
  ``checkpoint_every`` kept episodes, and on Ctrl-C/SIGTERM. A resume after a hard kill rolls the
  dataset back to the checkpoint and redoes the tries after it (same seeds, same demos).

Interrupting (Ctrl-C, SIGTERM) loses only the episode in progress: the dataset is finalized and
:func:`collect` returns with ``interrupted=True``; ``collect(..., resume=True)`` (the default)
re-opens it and goes on where it stopped.

At ~600 lines this module is over the house's 500: the options, one try and the loop over tries
are read together (a try's outcome is what the loop logs and keeps); the dataset on disk is
:mod:`.dataset`, the signal handling :mod:`harvest_bt.interrupts`, the tries on Ray workers
:mod:`.parallel`.
"""

from __future__ import annotations

import contextlib
import copy
import json
import logging
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from harvest_bt.drivers.detectors import detector_type, make_learned_detector
from harvest_bt.interrupts import interrupts_deferred, sigterm_as_interrupt
from harvest_bt.drivers.sim.canopies import CANOPIES, canopy_params, check_layouts
from harvest_bt.policy.features import DEFAULT_IMAGE_SHAPE
from harvest_bt.session import Session

from .dataset import LOG_FILE, open_collection, write_checkpoint
from .encoder import quiet_video_encoder
from .recorder import DemoRecorder
from .teleop import teleop_identity
from .schema import FPS, REPO_ID, TASK, USE_VIDEOS

log = logging.getLogger("harvest_bt.collect")

#: the handover step range of recovery demonstrations: 1 to 6 s into the attempt at 12 Hz, i.e. from
#: the first chunk's approach to the last centimetres before the close, where the learner's errors are
DEFAULT_HANDOVER = (12, 72)
#: the handover range of offset recovery demonstrations: from the pre-grasp point (about step 26 of
#: a demonstration, p10 16) to before the close (step 65, p10 55), where the offset approach is near
#: the fruit but has not closed on it
DEFAULT_OFFSET_HANDOVER = (20, 52)
#: the evaluation presets' generator seeds (drivers/sim/presets.py); never used for demonstrations
PRESET_SEEDS = frozenset({11, 23, 37, 41})

OPTIONS = {
    "image_shape": DEFAULT_IMAGE_SHAPE,   # (H, W) of the recorded wrist images
    "use_videos": USE_VIDEOS,             # images as AV1 video (True) or PNG in parquet (False)
    "masks": True,                        # also record the fruit-mask image (the act-mask baseline's input)
    "repo_id": REPO_ID,                   # a local name; nothing is pushed
    "tree": "harvest",
    "profile": "sim",
    "config": None,                       # dict merged into the profile's config (one level deep)
    "detector": None,                     # the detector config e_t comes from (default: the profile's, under config)
    "params": None,                       # tree parameter overrides (max_attempts is ``attempts``)
    "attempts": 1,                        # attempts per canopy: 1 = a first attempt on a fresh canopy; N > 1 runs
                                          # the harvest tree on to N attempts and keeps every successful one
    "layouts": "mixed",                   # each try's canopy drawn from a named distribution (drivers/sim/canopies.py:
                                          # "mixed", "occluded") or "fixed": the generator's defaults for every try
    "targets": "varied",                  # "varied": every other try picks the nearest fruit (w_o = 0);
                                          # "scheduler": always the eq. (8) choice (least occluded first)
    "trees": None,                        # extra tree files/dirs, as `--trees`
    "max_tries": None,                    # tries this call may make; default 2·episodes + 20
    "checkpoint_every": 10,               # kept episodes between finalize/resume checkpoints
    "max_ticks": 20_000,                  # per try
    "overwrite": False,                   # with resume=False: delete an existing dataset in out_dir
    "learner": None,                      # recovery demonstrations: a policy checkpoint that drives each
                                          # attempt until the handover (:mod:`.handover`)
    "offset": None,                       # offset recovery demonstrations: (min, max) m off the approach line that
                                          # the offset demonstrator aims at until the handover (:mod:`.handover`)
    "handover": None,                     # (first, last) executed action at which the demonstrator takes over;
                                          # default DEFAULT_HANDOVER (learner), DEFAULT_OFFSET_HANDOVER (offset)
    "teleop": None,                       # teleoperated demonstrations: {type: a LeRobot teleoperator, config:
                                          # {its fields}, mapping: joint|cartesian, ...} (:mod:`.teleop`)
    "workers": 1,                         # > 1: the tries as Ray tasks (:mod:`.parallel`); the same dataset
    "address": None,                      # an existing Ray cluster (its CPUs, or ``workers`` of them)
}


@dataclass
class CollectReport:
    """What one :func:`collect` call did (kept/dropped/frames of this call; totals of the dataset)."""

    kept: int
    dropped: int
    reasons: Counter
    frames: int
    wall_s: float
    out_dir: Path | None = None
    total_episodes: int = 0
    total_frames: int = 0
    tries: int = 0
    resumed_from: int = 0
    interrupted: bool = False
    complete: bool = False
    record_s: float = 0.0
    episodes_s: list[float] = field(default_factory=list)

    def format(self) -> str:
        """A few lines for the terminal: kept, dropped and why, the dataset's totals."""
        per = f", {self.wall_s / self.tries:.1f} s per try" if self.tries else ""
        lines = [f"kept {self.kept} demonstration(s) ({self.frames} frames), dropped {self.dropped} "
                 f"in {self.tries} tries, {self.wall_s:.1f} s{per}"]
        if self.reasons:
            lines.append("dropped: " + ", ".join(f"{r} ×{n}" for r, n in self.reasons.most_common()))
        state = "interrupted" if self.interrupted else ("complete" if self.complete else "incomplete (max_tries reached)")
        lines.append(f"dataset {self.out_dir}: {self.total_episodes} episodes, {self.total_frames} frames"
                     f"{f' (resumed at {self.resumed_from})' if self.resumed_from else ''}; {state}")
        return "\n".join(lines)


def episode_seed(seed: int, index: int) -> int:
    """The layout/noise seed of try ``index`` of a collection seeded ``seed`` (never a preset's seed)."""
    salt = 0
    while True:
        words = [int(seed), int(index)] + ([salt] if salt else [])
        value = int(np.random.SeedSequence(words).generate_state(1, dtype=np.uint32)[0])
        if value not in PRESET_SEEDS:
            return value
        salt += 1


# -- one try --------------------------------------------------------------------------------------------------


@dataclass
class _Try:
    index: int
    seed: int
    attempt_index: int = 0
    layout: str | None = None
    layout_params: dict[str, Any] | None = None
    fruits: int | None = None
    success: bool = False
    reason: str | None = None
    frames: list = field(default_factory=list)
    attempt: dict[str, Any] | None = None
    end_reason: str | None = None
    record_s: float = 0.0
    wall_s: float = 0.0
    handover_step: int | None = None
    offset: tuple[float, float] | None = None  # offset recovery: (magnitude m, angle rad) of the aim
    learner_steps: int = 0
    failed_before_handover: bool | None = None  # for a failed recovery try


def handover_step(seed: int, handover: tuple[int, int], attempt: int = 1) -> int:
    """The handover step of attempt ``attempt`` (1, 2, …) of the try seeded ``seed``: uniform in
    ``handover`` = (first, last), inclusive; each attempt its own draw (the first attempt's is the
    draw a one-attempt collection makes)."""
    first, last = handover
    key = [int(seed), 0x4A5D] if int(attempt) <= 1 else [int(seed), 0x4A5D, int(attempt)]
    return int(np.random.default_rng(key).integers(first, last + 1))


def _run_try(index: int, seed: int, session: Session, settings: dict[str, Any], overrides: dict[str, Any],
             learner: Any = None, teleop: Any = None) -> list[_Try]:
    """Try ``index``: one canopy, the tree run for up to ``settings["attempts"]`` attempts; one
    :class:`_Try` per attempt made (one with the reason when the run made none)."""
    t0 = time.perf_counter()
    result = _Try(index=index, seed=seed)
    edits: dict[str, Any] = {"layout": None}  # generated from the seed
    result.layout_params = canopy_params(settings["layouts"], seed)
    if result.layout_params is not None:
        edits["layout_params"] = dict(result.layout_params)
    if "policy" in session.profile.config:
        edits["policy"] = {"type": "demonstrator"}  # the demonstrations are the scripted demonstrator's
    try_session = session.with_config(edits).with_config(settings["config"] or {}, merge=True)
    if settings["detector"] is not None:
        try_session = try_session.with_config({"detector": settings["detector"]})
    try:
        drivers = try_session.open_drivers(seed=seed)
    except ValueError as err:  # e.g. a generated layout whose fruits do not fit
        result.reason = f"layout: {err}"
        result.wall_s = time.perf_counter() - t0
        return [result]
    world = drivers.extras.get("world")
    layout = getattr(world, "layout", None)
    result.layout = getattr(layout, "name", None) or f"seed-{seed}"
    result.fruits = len(layout.fruits) if layout is not None else None
    recorder = DemoRecorder(drivers, settings["image_shape"], masks=bool(settings["masks"]))
    start = 0
    operator = contextlib.nullcontext()
    if teleop is not None:  # the operator's device gives every executed action of the policy phase
        from .handover import AttemptProgress
        from .teleop import teleoperation

        operator = teleoperation(teleop, settings["teleop"], drivers, AttemptProgress(recorder).attempt,
                                 chunk_size=max(int(try_session.params.get("k", 50)), 1))
        drivers.policy = operator.policy
    if settings["offset"] is not None:
        from .handover import OffsetDemonstrator, draw_offset

        result.offset = draw_offset(seed, settings["offset"])
        learner = OffsetDemonstrator(try_session.make_policy({"type": "demonstrator"}, seed), *result.offset)
    if learner is not None:
        from .handover import AttemptProgress, HandoverPolicy

        start = result.handover_step = handover_step(seed, settings["handover"])
        learner.reset()
        if settings["attempts"] > 1:  # a handover on every attempt, each at its own step
            progress = AttemptProgress(recorder)
            drivers.policy = HandoverPolicy(
                learner, drivers.policy,
                lambda: handover_step(seed, settings["handover"], max(progress.attempt(), 1)),
                steps_executed=progress.steps)
        else:
            drivers.policy = HandoverPolicy(learner, drivers.policy, start,
                                            steps_executed=lambda: len(recorder.frames) + recorder.rejected)
    try:
        with recorder, operator:  # the operator's actions go through the recorder
            report = try_session.run(drivers, out_dir=None, max_ticks=settings["max_ticks"], **overrides)
    finally:
        drivers.close()
    result.end_reason = report.end_reason
    result.record_s = recorder.record_time_s
    if report.error is not None or not report.attempts:
        result.reason = f"fault: {report.error.error}" if report.error is not None else f"no attempt ({report.end_reason})"
        result.wall_s = time.perf_counter() - t0
        return [result]
    results = []
    for i, attempt in enumerate(report.attempts):
        one = copy.copy(result) if i else result
        one.attempt_index, one.attempt = i, attempt
        one.frames = recorder.frames if len(report.attempts) == 1 else _frames_of(recorder.frames, attempt)
        if i:
            one.record_s = 0.0  # the try's recording time is counted once
        if learner is not None:
            start = one.handover_step = handover_step(seed, settings["handover"], int(attempt.get("attempt", i + 1)))
        one.learner_steps = min(start, len(one.frames))
        one.success = bool(attempt.get("success"))
        if not one.success:
            one.reason = attempt.get("failure_reason") or "unknown"
        elif not one.frames:
            one.success, one.reason = False, "no policy action recorded"
        elif len(one.frames) <= start:
            one.success, one.reason = False, "the learner finished before the handover"  # the step: in the log
        if learner is not None and one.reason is not None:
            one.failed_before_handover = _failed_before(world, attempt, one.frames, start)
        one.frames = one.frames[start:] if one.success else []
        results.append(one)
    wall_s = time.perf_counter() - t0
    for one in results:
        one.wall_s = wall_s  # the try's, on each of its attempts
    return results


def _frames_of(frames: list, attempt: dict[str, Any]) -> list:
    """The recorded frames of one attempt of a multi-attempt run: those stamped within its start and end
    on the run clock (policy actions only happen inside an attempt)."""
    t_start, t_end = float(attempt["t_start"]), float(attempt["t_end"])
    return [f for f in frames if t_start <= f.stamp <= t_end]


def _failed_before(world: Any, attempt: dict[str, Any], frames: list, start: int) -> bool | None:
    """Whether a recovery try's target left its magnet before the demonstrator took over (the
    learner knocked it off), from the sim's detach time; None where that cannot be told."""
    fruit_id = attempt.get("fruit_id")
    if world is None or fruit_id is None or not hasattr(world, "fruit_state"):
        return None
    detached = world.fruit_state(int(fruit_id)).detached_at
    if detached is None:
        return len(frames) <= start  # not knocked: failed before the handover only if it never came
    return len(frames) <= start or detached < frames[start].stamp


# -- the collection -------------------------------------------------------------------------------------------


def _settings(seed: int, options: dict[str, Any]) -> dict[str, Any]:
    unknown = set(options) - set(OPTIONS)
    if unknown:
        raise TypeError(f"collect(): unknown option(s) {sorted(unknown)} (allowed: {sorted(OPTIONS)})")
    settings = {**copy.deepcopy(OPTIONS), **options, "seed": int(seed)}
    shape = tuple(int(v) for v in settings["image_shape"])
    if len(shape) != 2 or min(shape) <= 0:
        raise ValueError(f"image_shape must be (height, width), got {settings['image_shape']!r}")
    settings["image_shape"] = shape
    workers = settings["workers"]
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be an integer ≥ 1, got {workers!r}")
    if int(settings["checkpoint_every"]) < 1:
        raise ValueError("checkpoint_every must be ≥ 1")
    attempts = settings["attempts"]
    if isinstance(attempts, bool) or not isinstance(attempts, int) or attempts < 1:
        raise ValueError(f"attempts must be an integer ≥ 1, got {attempts!r}")
    offset = settings["offset"]
    if offset is not None:
        if settings["learner"] is not None:
            raise ValueError("one learner per collection: a learner checkpoint or an offset, not both")
        try:
            low, high = (float(v) for v in offset)
        except (TypeError, ValueError):
            raise ValueError(f"offset must be (min, max) metres off the approach line, got {offset!r}") from None
        if not (np.isfinite(low) and np.isfinite(high) and 0 <= low <= high <= 0.1):
            raise ValueError(f"offset must be 0 ≤ min ≤ max ≤ 0.1 m, got {offset!r}")
        settings["offset"] = (low, high)
    if attempts > 1 and offset is not None:
        raise ValueError("offset recovery demonstrations take one attempt per canopy (attempts 1; the offset is "
                         f"drawn per try), got attempts {attempts}")
    check_layouts(settings["layouts"])
    if settings["targets"] not in ("varied", "scheduler"):
        raise ValueError(f"targets must be 'varied' or 'scheduler', got {settings['targets']!r}")
    handover = settings["handover"]
    if handover is None:
        handover = DEFAULT_OFFSET_HANDOVER if offset is not None else DEFAULT_HANDOVER
    try:
        first, last = (int(v) for v in handover)
    except (TypeError, ValueError):
        raise ValueError(f"handover must be (first, last) executed steps, got {handover!r}") from None
    if not 0 <= first <= last:
        raise ValueError(f"handover must be 0 ≤ first ≤ last, got {handover!r}")
    settings["handover"] = (first, last)
    if settings["learner"] is not None:
        settings["learner"] = str(settings["learner"])
    if settings["teleop"] is not None:
        from .teleop import check_teleop

        settings["teleop"] = check_teleop(settings["teleop"], settings)
    return settings


def try_overrides(index: int, settings: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """The tree overrides of try ``index``. With one attempt per fresh layout the scheduler of eq. (8)
    always takes the least-occluded fruit, so the demonstrations would never show an occluded one;
    ``targets: varied`` makes every other try take the nearest fruit instead (w_o = 0), whatever its φ."""
    if settings["targets"] == "varied" and index % 2 == 1:
        return {**overrides, "w_o": 0.0}
    return overrides


def _identity(settings: dict[str, Any]) -> dict[str, Any]:
    """What must not change between the sessions of one collection."""
    return {"seed": settings["seed"], "tree": settings["tree"], "profile": settings["profile"],
            "config": settings["config"] or {}, "params": settings["params"] or {}, "targets": settings["targets"],
            "image_shape": list(settings["image_shape"]), "use_videos": bool(settings["use_videos"]),
            "masks": bool(settings["masks"]),
            "fps": FPS, "task": TASK, "demonstrator": settings.get("demonstrator"), **_learner_identity(settings),
            **({"teleop": teleop_identity(settings["teleop"])} if settings["teleop"] is not None else {}),
            **_layouts_identity(settings), **_detector_identity(settings),
            **({"attempts": settings["attempts"]} if settings["attempts"] > 1 else {})}


def _detector_identity(settings: dict[str, Any]) -> dict[str, Any]:
    """The detector that e_t comes from (nothing for the sim's ground truth, so datasets collected
    before the learned detector existed, all on the ground truth, resume with ``--detector ground_truth``)."""
    detector = settings["effective_detector"]
    if detector is None or detector_type(detector) == "ground_truth":
        return {}
    return {"detector": detector}


def _layouts_identity(settings: dict[str, Any]) -> dict[str, Any]:
    """The canopy distribution (nothing for ``fixed``, so datasets from before ``mixed`` existed resume
    with ``layouts: fixed``)."""
    if settings["layouts"] == "fixed":
        return {}
    return {"layouts": settings["layouts"], "canopy": json.loads(json.dumps(CANOPIES[settings["layouts"]]))}


def _learner_identity(settings: dict[str, Any]) -> dict[str, Any]:
    """The learner (checkpoint or offset) and handover range of a recovery collection (nothing for
    ordinary demonstrations, so datasets from before recovery collection existed resume unchanged)."""
    if settings["offset"] is not None:
        return {"offset": list(settings["offset"]), "handover": list(settings["handover"])}
    if settings["learner"] is None:
        return {}
    return {"learner": settings["learner"], "handover": list(settings["handover"])}


def _log_entry(outcome: _Try, recovery: bool, multi_attempt: bool) -> dict[str, Any]:
    """The collect_log.jsonl line of one attempt (one try when it takes one attempt)."""
    attempt = outcome.attempt or {}
    entry = {"try": outcome.index, "seed": outcome.seed, "layout": outcome.layout,
             "layout_params": outcome.layout_params, "fruits": outcome.fruits, "kept": outcome.success,
             "reason": outcome.reason, "frames": len(outcome.frames), "end_reason": outcome.end_reason,
             "fruit_id": attempt.get("fruit_id"), "phi": attempt.get("phi"),
             "cycle_time_s": attempt.get("cycle_time_s"), "wall_s": round(outcome.wall_s, 3)}
    if multi_attempt:
        entry["attempt"] = outcome.attempt_index + 1
    if recovery:
        entry.update(handover_step=outcome.handover_step, learner_steps=outcome.learner_steps,
                     failed_before_handover=outcome.failed_before_handover)
    if outcome.offset is not None:
        entry.update(offset_m=round(outcome.offset[0], 5), offset_deg=round(float(np.degrees(outcome.offset[1])), 1))
    return entry


def collect(out_dir: Path, episodes: int, seed: int = 0, resume: bool = True, progress: bool = True,
            **options: Any) -> CollectReport:
    """Collect demonstrations into the LeRobotDataset at ``out_dir`` until it holds ``episodes``.

    ``resume`` (default) re-opens a dataset already there and goes on from its last try; otherwise an
    existing dataset is an error (``overwrite=True`` deletes it first). ``progress`` prints one line
    per try (kept or dropped and why) and, on a terminal, a tqdm bar with the kept/dropped counts. ``options``: see :data:`OPTIONS` (``image_shape``, ``use_videos``,
    ``repo_id``, ``tree``, ``profile``, ``config``, ``params``, ``trees``, ``max_tries``,
    ``checkpoint_every``, ``max_ticks``, ``overwrite``, ``learner``, ``offset``, ``handover``,
    ``workers``, ``address``). Ctrl-C/SIGTERM stop after finalizing the dataset (the episode in
    progress is lost) and return with ``interrupted=True``. With ``workers`` > 1 (or an ``address``)
    the tries run on Ray workers and this process writes their episodes in try order: the dataset a
    sequential collection with the same seed makes (:mod:`.parallel`).
    """
    with quiet_video_encoder():
        return _collect(out_dir, episodes, seed, resume, progress, options)


def _collect(out_dir: Path, episodes: int, seed: int, resume: bool, progress: bool,
             options: dict[str, Any]) -> CollectReport:
    """:func:`collect`'s body (its ``options`` as a dict)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from tqdm import tqdm

    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    if int(episodes) < 0:
        raise ValueError("episodes must be ≥ 0")
    settings = _settings(seed, options)
    # one attempt per demonstration, `attempts` per canopy; bad input fails here, before any dataset
    session = Session.create(settings["tree"], settings["profile"], trees=settings["trees"] or (),
                             params=settings["params"]).with_params(max_attempts=settings["attempts"])
    overrides = session.overrides
    learner = None
    recovery = settings["learner"] is not None or settings["offset"] is not None
    if settings["learner"] is not None:  # a bad checkpoint fails here, before any dataset
        from harvest_bt.policy.lerobot import LeRobotPolicy

        learner = LeRobotPolicy.from_checkpoint(settings["learner"])
    device = None
    if settings["teleop"] is not None:  # an unknown type or a device that does not connect fails here
        from .teleop import make_teleoperator, teleop_config

        kind = settings["teleop"]["type"]
        device = make_teleoperator(teleop_config(kind, settings["teleop"]["config"]), kind)

    # the detector and the demonstrator's options as the tries will build them (the profile's, under overrides)
    settings["effective_detector"] = (settings["detector"] or (settings["config"] or {}).get("detector")
                                      or session.profile.config.get("detector"))
    if _detector_identity(settings):  # a learned detector's checkpoint that does not load fails here
        make_learned_detector(settings["effective_detector"])
    settings["demonstrator"] = {**(session.profile.config.get("demonstrator") or {}),
                                **((settings["config"] or {}).get("demonstrator") or {})}
    pool = None
    if settings["address"] is not None or (settings["workers"] or 1) > 1:  # Ray, reachable, before any dataset
        from harvest_bt.learning.workers import WorkerPool

        pool = WorkerPool(settings["workers"], settings["address"]).__enter__()
    try:
        dataset, next_try, have = open_collection(out_dir, settings, _identity(settings), resume)
    except BaseException:
        if pool is not None:
            pool.__exit__(None, None, None)
        raise
    report = CollectReport(kept=0, dropped=0, reasons=Counter(), frames=0, wall_s=0.0, out_dir=out_dir,
                           resumed_from=have, total_episodes=have, total_frames=int(dataset.meta.total_frames))
    max_tries = settings["max_tries"] if settings["max_tries"] is not None else 2 * int(episodes) + 20
    bar = tqdm(total=int(episodes), initial=min(have, int(episodes)), unit="demo", dynamic_ncols=True,
               disable=None if progress else True, desc="collect")  # None: no bar off a terminal, lines still
    say = bar.write if progress else (lambda s: None)
    if have:
        say(f"resuming {out_dir}: {have} episode(s) there, next try {next_try}")
    state = {"dataset": dataset, "next_try": next_try, "since_checkpoint": 0}

    def wanted() -> bool:
        return report.total_episodes < int(episodes) and report.tries < max_tries

    def take(index: int, outcomes: list[_Try]) -> bool:
        """Write try ``index``'s outcomes (tries come in order); False when no more tries are wanted."""
        with interrupts_deferred():
            for outcome in outcomes:
                entry = _log_entry(outcome, recovery, settings["attempts"] > 1)
                if outcome.success:
                    for frame in outcome.frames:
                        state["dataset"].add_frame(frame.to_lerobot(TASK))
                    state["dataset"].save_episode()
                    entry["episode_index"] = report.total_episodes
                    report.kept += 1
                    report.frames += len(outcome.frames)
                    report.total_episodes += 1
                    report.total_frames += len(outcome.frames)
                    state["since_checkpoint"] += 1
                    bar.update(1)
                else:
                    report.dropped += 1
                    report.reasons[outcome.reason] += 1
                with open(out_dir / LOG_FILE, "a") as fh:
                    fh.write(json.dumps(entry) + "\n")
                report.record_s += outcome.record_s
                phi = entry["phi"]
                what = (f"kept as episode {entry['episode_index']}, {entry['frames']} frames" if outcome.success
                        else f"dropped: {outcome.reason}")
                which = f", attempt {outcome.attempt_index + 1}" if settings["attempts"] > 1 else ""
                took = f" ({outcome.wall_s:.1f} s)" if outcome is outcomes[-1] else ""  # the try's time
                say(f"  try {index:3d} ({outcome.layout}{which}): fruit {entry['fruit_id']}"
                    f"{'' if phi is None else f', φ={phi:.2f}'}: {what}{took}")
            state["next_try"] = index + 1
            report.tries += 1
            report.episodes_s.append(outcomes[-1].wall_s)
            bar.set_postfix(kept=report.kept, dropped=report.dropped, refresh=False)
            if state["since_checkpoint"] >= int(settings["checkpoint_every"]) and report.total_episodes < int(episodes):
                state["dataset"].finalize()
                write_checkpoint(out_dir, state["next_try"])
                state["dataset"] = LeRobotDataset.resume(settings["repo_id"], root=out_dir)
                state["since_checkpoint"] = 0
        return wanted()

    try:
        with sigterm_as_interrupt():
            if pool is None:
                while wanted():
                    index = state["next_try"]
                    take(index, _run_try(index, episode_seed(settings["seed"], index), session, settings,
                                         try_overrides(index, settings, overrides), learner=learner,
                                         teleop=device))
            elif wanted():
                from .parallel import run_tries_on_workers

                run_tries_on_workers(pool, session, settings, overrides, state["next_try"],
                                     max_tries - report.tries, int(episodes) - report.total_episodes, take)
    except KeyboardInterrupt:
        report.interrupted = True
        say("interrupted: finalizing the dataset (the try in progress is lost)")
    except BaseException:
        # an error while writing may leave a half-saved episode: flush the files, but keep the last
        # checkpoint, so that a resume rolls back to it
        bar.close()
        with contextlib.suppress(Exception):
            state["dataset"].finalize()
        raise
    finally:
        if pool is not None:
            pool.__exit__(None, None, None)
        if device is not None:
            device.disconnect()
    bar.close()
    state["dataset"].finalize()
    write_checkpoint(out_dir, state["next_try"])
    report.complete = report.total_episodes >= int(episodes)
    report.wall_s = time.perf_counter() - t_start
    return report
