"""The paper's evaluation (Section IV-B/C, Tables I and II): every method on the same cases.

``evaluate(methods, out_dir, cases=25, seed=0)`` runs, for each method, the tree on the four preset
layouts of the sim profile in turn (``sparse``, ``moderate``, ``dense``, ``clustered``: 25 fruits,
never used for demonstrations). ``seed`` varies the layouts reproducibly: seed 0 is the four presets
themselves, seed n ≥ 1 their variant n (:func:`~harvest_bt.drivers.sim.presets.preset_variant`: each
preset's fruit count, leaf density and clustering with another generator seed, never a preset's and
salted apart from the demonstrations' seeds), and it seeds the sensor and detector noise. Several
seeds (``seed=[0, 2, 6]``, CLI ``--seed 0,2,6-8``) pool their layouts: each round runs the four
layouts of every seed in turn, so a larger ``cases`` spreads over more fruit (Table II's rare heavily
occluded bin gets cases from every variant) instead of re-running the same four layouts with new
noise. On each layout the tree runs the loop of Algorithm 1 until the
candidate set is empty (or the method has ``cases`` attempts: the episode gets ``max_attempts`` = the
attempts still needed). One attempt is one case; the 10 s attempt budget is the tree's
``attempt_budget``. When a round over the presets gives fewer than ``cases`` attempts, the presets
are run again with another noise seed (derived from ``seed`` and the round), up to ``max_rounds``
rounds; a method that still has fewer is reported as incomplete. Every method sees the same
sequence of (layout, noise seed) episodes, so the cases are the same up to what the method does.

A method is a policy spec: ``None`` or ``"demonstrator"`` (the scripted demonstrator of the profile)
or a path to an ACT checkpoint (``{type: act, checkpoint: PATH}``, loaded once per method).

Files in ``out_dir`` (rewritten after every episode, so an interrupted evaluation keeps what it had):

- ``<method>/attempts.jsonl``: every attempt record (:mod:`harvest_bt.behaviours.episode`) plus
  ``method``, ``layout``, ``round``, ``episode``, ``noise_seed``; appended as each attempt ends.
- ``<method>/episodes.jsonl``: one line per episode (layout, round, seed, attempts, end reason, wall).
- ``<method>/runs/<round>-<layout>/``: the run dumps of each episode, only with ``dumps=True``.
- ``table1.{md,csv,json}`` (:mod:`.tables`): methods × success, approach success, mean cycle time over successes,
  attempts, failure reasons (:func:`harvest_bt.metrics.summarise`); a method that crashed says
  ``failed: <reason>``.
- ``table2.{md,csv,json}``: success, approach success and mean cycle time by occlusion level φ.
- ``table1.png`` (success and approach success per method), ``table2.png`` (success by φ bin).
- ``eval.json``: the settings, the episode plan, per-method status, wall time.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from harvest_bt.detection.checkpoints import DEFAULT_DETECTOR
from harvest_bt.drivers.detectors import detector_type, make_learned_detector
from harvest_bt.drivers.profiles import Profile
from harvest_bt.drivers.sim import presets as sim_layouts
from harvest_bt.method.params import EXECUTION
from harvest_bt.metrics import summarise
from harvest_bt.outputs import write_atomic

from .episodes import DEMONSTRATOR, EpisodeJob, EpisodeResult, PolicyCache, jsonable, policy_config, run_episode
from .sweep import GLOB_CHARS, RUN_PREFIX, expand_glob, expand_run, write_sweep
from .tables import seed_text, table1_markdown, write_tables

log = logging.getLogger("harvest_bt.evaluate")

#: the evaluation layouts, in the order they are run (drivers/sim/presets.py)
EVAL_LAYOUTS = ("sparse", "moderate", "dense", "clustered")
#: the occlusion experiment's layouts (every fruit behind exactly 0, 1, 2 or 4 front leaves): Table II by
#: level with every level populated, where the protocol's layouts give few heavily occluded attempts
OCCLUSION_LAYOUTS = tuple(sim_layouts.OCCLUSION_LAYOUTS)
#: the layout sets ``--layouts`` names
LAYOUT_SETS = {"protocol": EVAL_LAYOUTS, "occlusion": OCCLUSION_LAYOUTS}


@dataclass
class MethodResult:
    """One method's evaluation: its attempts (with method/layout/round), summary and status."""

    name: str
    spec: str | None
    attempts: list[dict[str, Any]] = field(default_factory=list)
    episodes: list[dict[str, Any]] = field(default_factory=list)
    error: str | None = None          # one line; set when the method crashed (its row says "failed")
    policy_name: str | None = None
    wall_s: float = 0.0

    @property
    def summary(self) -> dict[str, Any]:
        return summarise(self.attempts)

    @property
    def failed(self) -> bool:
        return self.error is not None


@dataclass
class EvalReport:
    """What :func:`evaluate` produced."""

    methods: dict[str, MethodResult]
    cases: int
    seed: int | list[int]
    out_dir: Path
    files: dict[str, Path] = field(default_factory=dict)
    wall_s: float = 0.0
    interrupted: bool = False
    detector: str = ""

    @property
    def summaries(self) -> dict[str, dict[str, Any]]:
        return {name: m.summary for name, m in self.methods.items()}

    @property
    def complete(self) -> bool:
        """Every method ran without a crash and reached ``cases`` attempts."""
        return not self.interrupted and all(not m.failed and len(m.attempts) >= self.cases
                                            for m in self.methods.values())

    def format(self) -> str:
        """Table I as Markdown, then where the files are."""
        lines = [table1_markdown(self.methods, self.cases).rstrip()]
        state = "interrupted" if self.interrupted else ("complete" if self.complete else "incomplete")
        lines.append(f"evaluation {state}: {len(self.methods)} method(s), {self.cases} cases each, "
                     f"seed {seed_text(self.seed)}, detector {self.detector}, {self.wall_s:.1f} s wall; "
                     f"output: {self.out_dir}")
        return "\n".join(lines)


# --------------------------------------------------------------------------------------------------
# the plan: which (round, layout, noise seed) episodes, in order


def describe_detector(config: dict[str, Any] | None) -> str:
    """The profile's detector in a few words: "learned (CKPT)" or "ground truth"."""
    config = dict(config or {})
    if detector_type(config) == "learned":
        return f"learned ({config.get('checkpoint', DEFAULT_DETECTOR)})"
    return "ground truth"


def round_seed(seed: int, round_index: int) -> int:
    """The sensor/detector noise seed of round ``round_index`` (round 0 uses ``seed`` itself)."""
    if round_index == 0:
        return int(seed)
    return int(np.random.SeedSequence([int(seed), int(round_index), 0xE7A1]).generate_state(1, dtype=np.uint32)[0]
               % (2**31 - 16))


def episode_plan(seed: int | Sequence[int], max_rounds: int,
                 layouts: tuple[str, ...] = EVAL_LAYOUTS) -> list[dict[str, Any]]:
    """The episodes every method runs, in order, until it has its cases: the layouts of variant ``seed``
    (0: the presets; several seeds: each one's in turn), round after round with the round's noise seed."""
    seeds = as_seeds(seed)
    return [{"round": r, "layout": name, "variant": s, "noise_seed": round_seed(s, r)}
            for r in range(max_rounds) for s in seeds for name in layouts]


def as_seeds(seed: int | Sequence[int]) -> list[int]:
    """One seed or several, as a list of ints."""
    return [int(seed)] if isinstance(seed, (int, np.integer)) else [int(s) for s in seed]


def parse_seeds(text: str) -> list[int]:
    """``"0"``, ``"0,2,6"`` or ``"1-4,9"`` → the seeds in order (each ≥ 0, no repeats); one-line
    ValueError naming the bad part."""
    seeds: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        lo, sep, hi = part.partition("-")
        try:
            values = list(range(int(lo), int(hi) + 1)) if sep else [int(part)]
        except ValueError:
            raise ValueError(f"--seed: {part!r} is not a seed (give N, N,M,… or A-B)") from None
        if sep and int(hi) < int(lo):
            raise ValueError(f"--seed: the range {part!r} is empty")
        seeds.extend(values)
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"--seed: {text!r} repeats a seed")
    return seeds


def parse_layouts(text: str) -> tuple[str, ...]:
    """``"protocol"`` (the paper's four), ``"occlusion"`` (the occlusion experiment's four) or named
    layouts ``"dense,occlusion-3"`` → the layout names in order; one-line ValueError naming the bad part."""
    text = str(text).strip()
    if text in LAYOUT_SETS:
        return LAYOUT_SETS[text]
    names = tuple(part.strip() for part in text.split(","))
    known = sim_layouts.list_layouts()
    for name in names:
        if name not in known:
            raise ValueError(f"--layouts: unknown layout {name!r} (sets: {', '.join(LAYOUT_SETS)}; "
                             f"layouts: {', '.join(known)})")
    if len(set(names)) != len(names):
        raise ValueError(f"--layouts: {text!r} repeats a layout")
    return names


def parse_methods(text: str) -> dict[str, str | None]:
    """``hp-act=runs/train-hp-act,act-rgb=PATH,demonstrator`` → ``{name: spec}`` (the CLI's ``--methods``).

    A bare name is the scripted demonstrator (``demonstrator``), a checkpoint folder of that name when
    one exists, else the shipped checkpoint of that name (``hp-act`` → ``shipped:hp-act``)."""
    methods: dict[str, str | None] = {}
    for item in (s.strip() for s in text.split(",")):
        if not item:
            continue
        name, sep, spec = item.partition("=")
        name, spec = name.strip(), spec.strip()
        if not name:
            raise ValueError(f"--methods: empty method name in {item!r}")
        if sep and not spec:
            raise ValueError(f"--methods: {name!r} has an empty checkpoint path")
        if name in methods:
            raise ValueError(f"--methods: method {name!r} given twice")
        if not sep and (name.startswith(RUN_PREFIX) or GLOB_CHARS.search(name)):  # a sweep: many checkpoints
            expanded = expand_run(name) if name.startswith(RUN_PREFIX) else expand_glob(name)
            for one, path in expanded.items():
                if one in methods:
                    raise ValueError(f"--methods: method {one!r} given twice")
                methods[one] = path
            continue
        if not sep:  # a bare name: the demonstrator, a checkpoint folder of that name, or the shipped one
            spec = None if name == DEMONSTRATOR else (name if Path(name).exists() else f"shipped:{name}")
        methods[name] = spec
    if not methods:
        raise ValueError("--methods: no method given")
    return methods


# --------------------------------------------------------------------------------------------------
# running


def _safe_dirname(name: str) -> str:
    keep = "".join(c if c.isalnum() or c in "-_." else "_" for c in name).strip(".")
    return keep or "method"


def evaluate(methods: dict[str, str | None], out_dir: Path, cases: int = 25, seed: int | Sequence[int] = 0,
             tree: str = "harvest",
             progress: bool = True, profile: str | Path | Profile = "sim", max_rounds: int = 4, dumps: bool = False,
             trees: list[str] | None = None, params: dict[str, Any] | None = None,
             max_ticks: int = 200_000, layouts: Sequence[str] = EVAL_LAYOUTS, queries: bool = False,
             keep_going: bool = False, workers: int | None = 1, address: str | None = None) -> EvalReport:
    """Evaluate each method on ``cases`` attempts over the preset layouts; write the tables (see the module doc).

    ``methods``: name → ``None``/``"demonstrator"`` (scripted demonstrator) or an ACT checkpoint path.
    ``seed`` picks the layouts (0: the presets; n: their variant n) and the sensor/detector noise
    (round 0 uses it, later rounds derive theirs from it); a list of seeds pools their layouts.
    ``max_rounds``: passes over the 4 presets at most. ``dumps``: also write each episode's run dumps
    (ticks.jsonl, replay.html, trace.npz, overlays; large). ``params``: tree parameter overrides
    (``max_attempts`` is set per episode). ``layouts``: the named layouts of a round, in order (default
    the protocol's four; :data:`OCCLUSION_LAYOUTS` for the occlusion experiment). A method that
    crashes is recorded as failed and the others still run. Ctrl-C stops after writing what was done (``interrupted=True``).
    ``queries``: for every checkpoint method also write ``queries.jsonl`` (each policy query beside the
    scripted demonstrator's chunk from the same state, with the attempt's ids; :mod:`.query_log`) and
    its lateral gain in ``eval.json``. ``keep_going``: a fault in a run (a driver or the policy that
    raised) ends only its episode, which records it (``episodes.jsonl``: ``fault``), and the method
    goes on; by default it fails the method (measuring faults is what ``keep_going`` is for).
    ``workers`` > 1 or an ``address`` runs the episodes as Ray tasks (:mod:`.parallel`): ``workers``
    local CPUs, or the cluster at ``address`` (with ``workers`` > 1 and no address, ``RAY_ADDRESS``
    if set), ``workers`` None there meaning all its CPUs. The same records in the same order as
    ``workers=1``, which runs the episodes here, one after another, without importing Ray.
    """
    from tqdm import tqdm

    from harvest_bt.session import Session

    from .query_log import lateral_gain, turn_taken

    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    cases = int(cases)
    if cases < 1:
        raise ValueError("cases must be ≥ 1")
    seeds = as_seeds(seed)
    if not seeds or any(s < 0 for s in seeds):
        raise ValueError(f"seed must be ≥ 0 (one or several), got {seed}")
    seed_value: int | list[int] = seeds[0] if len(seeds) == 1 else seeds
    layouts = tuple(layouts)
    if not layouts:
        raise ValueError("no layout to evaluate on")
    if not methods:
        raise ValueError("no method to evaluate")
    dirs = {name: _safe_dirname(name) for name in methods}
    if len(set(dirs.values())) != len(dirs):
        raise ValueError(f"method names collide as folder names: {sorted(methods)}")
    parallel = address is not None or (workers or 1) > 1
    if parallel:
        from harvest_bt.learning.workers import WorkerPool, import_ray

        import_ray(workers)  # "needs Ray" before anything else happens
    session = Session.create(tree, profile, trees=trees or (), params=params)  # bad input fails here, before any run
    base_profile = session.profile
    if "layout" not in base_profile.config or "policy" not in base_profile.config:
        raise ValueError(f"profile '{base_profile.name}' has no layouts/policy: the evaluation needs the sim profile")
    detector_config = base_profile.config.get("detector")
    if detector_type(detector_config) == "learned":
        make_learned_detector(detector_config)  # a checkpoint that does not load fails here, once
    session.with_params(max_attempts=1)  # the per-episode override is valid for this tree
    overrides = session.overrides
    plan = episode_plan(seeds, max_rounds, layouts)
    results = {name: MethodResult(name=name, spec=None if spec is None else str(spec)) for name, spec in methods.items()}
    out_dir.mkdir(parents=True, exist_ok=True)
    settings = {"cases": cases, "seed": seed_value, "tree": tree, "profile": base_profile.name,
                "detector": jsonable(base_profile.config.get("detector")),
                "max_rounds": max_rounds, "layouts": list(layouts), "overrides": jsonable(overrides),
                "methods": {n: results[n].spec for n in methods}}
    executed = int(session.params.get("k", EXECUTION.k))
    query_records: dict[str, list[dict[str, Any]]] = {name: [] for name in methods}
    report = EvalReport(methods=results, cases=cases, seed=seed_value, out_dir=out_dir,
                        detector=describe_detector(base_profile.config.get("detector")))

    def write_all(current: str | None = None) -> None:
        report.wall_s = time.perf_counter() - t_start
        report.files.update(write_tables(results, out_dir, cases,
                                         extra={"seed": seed_value, "tree": tree, "layouts": list(layouts)}))
        report.files.update({f"sweep_{k}": v for k, v in write_sweep(results, out_dir, cases).items()})
        state = dict(settings, plan=plan, wall_s=round(report.wall_s, 2), interrupted=report.interrupted,
                     running=current, status={n: {"attempts": len(m.attempts), "episodes": len(m.episodes),
                                                  "error": m.error} for n, m in results.items()})
        if queries:
            state["lateral_gain"] = {n: lateral_gain(r) for n, r in query_records.items() if r}
            state["turn_taken"] = {n: turn_taken(r) for n, r in query_records.items() if r}
        report.files["eval_json"] = out_dir / "eval.json"
        write_atomic(report.files["eval_json"], json.dumps(state, indent=1, ensure_ascii=False))

    pool = WorkerPool(workers, address).__enter__() if parallel else None  # an unreachable cluster: here, before any file
    if pool is not None:
        log.info("eval: %d Ray worker(s)%s", pool.slots, f" on {pool.address}" if pool.address else "")
    for name in methods:  # fresh logs: an evaluation folder is one evaluation
        mdir = out_dir / dirs[name]
        mdir.mkdir(parents=True, exist_ok=True)
        compared = queries and policy_config(methods[name])["type"] != DEMONSTRATOR
        for f in ("attempts.jsonl", "episodes.jsonl") + (("queries.jsonl",) if compared else ()):
            (mdir / f).write_text("")
        report.files[f"{name}/attempts"] = mdir / "attempts.jsonl"
        report.files[f"{name}/episodes"] = mdir / "episodes.jsonl"
    write_all()

    bar = tqdm(total=len(methods) * cases, unit="case", dynamic_ncols=True, desc="eval",
               disable=None if progress else True)  # None: no bar off a terminal; the lines still print
    say = bar.write if progress else (lambda s: None)

    def make_job(name: str, index: int, max_attempts: int) -> EpisodeJob:
        ep = plan[index]
        variant = f"~{ep['variant']}" if ep["variant"] else ""
        run_dir = out_dir / dirs[name] / "runs" / f"{ep['round']}-{ep['layout']}{variant}" if dumps else None
        return EpisodeJob(method=name, spec=results[name].spec, index=index, ep=ep, max_attempts=max_attempts,
                          run_dir=run_dir, max_ticks=max_ticks, keep_going=keep_going, queries=queries,
                          executed=executed)

    def accept(result: EpisodeResult, streamed: bool = False) -> bool:
        """Take an episode's result in plan order (``streamed``: its attempts were written and
        counted as they ended); False once the method is done (its cases reached, or it failed)."""
        name = result.job.method
        m, mdir = results[name], out_dir / dirs[name]
        had = len(m.attempts) - (len(result.attempts) if streamed else 0)
        _cut_to_cases(result, cases - had)
        m.policy_name = m.policy_name or result.policy_name
        if not streamed:
            with open(mdir / "attempts.jsonl", "a") as fh:
                fh.writelines(json.dumps(row, ensure_ascii=False) + "\n" for row in result.attempts)
            m.attempts.extend(result.attempts)
            bar.update(len(result.attempts))
        if result.queries:
            with open(mdir / "queries.jsonl", "a") as fh:
                fh.writelines(json.dumps(q, ensure_ascii=False) + "\n" for q in result.queries)
            query_records[name].extend(result.queries)
        m.episodes.append(result.record())
        with open(mdir / "episodes.jsonl", "a") as fh:
            fh.write(json.dumps(m.episodes[-1], ensure_ascii=False) + "\n")
        s = m.summary
        say(f"{name}: {result.job.ep['layout']} (round {result.job.ep['round']}): {len(result.attempts)} "
            f"attempt(s) this episode; {s['attempts']}/{cases} attempts, {s['successes']} successes"
            + (f"; FAILED: {result.error}" if result.error else ""))
        m.error = result.error
        write_all(current=name)
        return m.error is None and len(m.attempts) < cases

    def stream(row: dict[str, Any]) -> None:
        """An attempt of the episode running in this process, written as it ends."""
        name = row["method"]
        results[name].attempts.append(row)
        with open(out_dir / dirs[name] / "attempts.jsonl", "a") as fh:
            fh.write(json.dumps(row, ensure_ascii=False) + "\n")
        bar.update(1)

    def finish(name: str, wall_s: float) -> None:
        m = results[name]
        m.wall_s = wall_s
        if not m.failed and len(m.attempts) < cases:
            say(f"{name}: only {len(m.attempts)} of {cases} cases in {max_rounds} round(s) over the layouts")
        bar.update(max(0, cases - min(cases, len(m.attempts))))  # the bar counts a method's cases as done

    try:
        if not parallel:
            for name in methods:
                policies = PolicyCache()  # this method's checkpoint, loaded once, dropped before the next
                started = time.perf_counter()
                for index in range(len(plan)):
                    result = run_episode(session, make_job(name, index, cases - len(results[name].attempts)),
                                         policies, seeds[0], on_attempt=stream)
                    if not accept(result, streamed=True):
                        break
                finish(name, time.perf_counter() - started)
        else:
            from .parallel import run_on_workers

            run_on_workers(pool, session, list(methods), len(plan), cases, seeds[0], make_job, accept, finish)
    except KeyboardInterrupt:
        report.interrupted = True
        say("interrupted: writing what was done")
    finally:
        bar.close()
        if pool is not None:
            pool.__exit__(None, None, None)
        write_all()
    return report


def _cut_to_cases(result: EpisodeResult, needed: int) -> None:
    """Keep the first ``needed`` attempts of an episode that reached the evaluation's cases.

    An episode run for more attempts than the method still needs (on a worker, dispatched before
    the episodes ahead of it had returned) has the same first ``needed`` attempts as one run for
    exactly ``needed``: the attempt budget acts only before an attempt starts. What it did after
    them is dropped, a fault included, and on either path such an episode ends "cases reached", so
    both write the same records (docs/design.md §13)."""
    if len(result.attempts) < needed or needed <= 0:
        return
    if len(result.attempts) == needed and str(result.attempts[-1].get("failure_reason") or "").startswith("fault"):
        return  # the fault cut the last attempt needed short: a run for exactly these ends the same way
    del result.attempts[needed:]
    kept = {row.get("attempt") for row in result.attempts}
    result.queries[:] = [q for q in result.queries if q.get("attempt") in kept]
    result.end_reason = "cases reached"
    result.error = result.fault = None
