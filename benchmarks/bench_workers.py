"""Ray workers against the in-process path, side by side in one run (issue goals: a 25-case
evaluation ≥ 1.7× faster on 2 workers than on 1 on this 2-core machine; per-episode overhead ≤ 5 %
of an episode's wall time).

1. ``eval --cases 25 --seed 0`` (or ``--cases``, ``--seed``) with the shipped hp-act and the sim's
   default (learned) detector (``--detector ground_truth``: the renderer's): in this process
   (``--workers 1``), then on 2 Ray workers. The attempt records are compared (they must be equal)
   and the wall times give the speed-up.
2. ``collect --episodes 20`` (ground-truth detector, the default image size), in-process and on 2
   workers, the datasets compared episode by episode (frame counts and the log).
3. What Ray costs: starting it (``ray.init`` with 2 workers), each task's round trip beyond the
   episode's own wall time as the worker measured it (sending the job, scheduling, returning the
   records), and the first episode on a fresh worker (the checkpoint and the detector loaded there).
4. On paper: a 100-case evaluation and a 1,000-demonstration collection on 8 and 64 cores, from the
   measured per-episode wall times (one worker per core, Ray's costs as measured here).

Run on a quiet machine: .venv/bin/python benchmarks/bench_workers.py [--out runs/bench-workers]
[--detector ground_truth] [--collect-episodes 0] [--cases 25] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import statistics
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")


def timed_pool():
    """Patch the pool so each task's submit → result time is kept (by task reference)."""
    from harvest_bt.learning import workers

    times: dict = {"submit": {}, "result": {}, "values": {}}
    submit, result = workers.WorkerPool.submit, workers.WorkerPool.result

    def timed_submit(self, shared, fn, job):
        ref = submit(self, shared, fn, job)
        times["submit"][ref] = time.perf_counter()
        return ref

    def timed_result(self, ref):
        value = result(self, ref)
        times["result"][ref] = time.perf_counter()
        times["values"][ref] = value
        return value

    workers.WorkerPool.submit, workers.WorkerPool.result = timed_submit, timed_result
    return times


def episode_walls(out: Path, method: str = "hp-act") -> list[float]:
    return [json.loads(line)["wall_s"] for line in (out / method / "episodes.jsonl").read_text().splitlines()]


def attempts(out: Path, method: str = "hp-act") -> list[dict]:
    return [json.loads(line) for line in (out / method / "attempts.jsonl").read_text().splitlines()]


def bench_eval(out: Path, times: dict, detector: str, cases: int, seeds: list[int]) -> dict:
    from harvest_bt.drivers.profiles import load_profile
    from harvest_bt.learning.evaluation.evaluate import evaluate

    profile = load_profile("sim")
    if detector == "ground_truth":
        profile = profile.with_config({"detector": {"type": "ground_truth"}})
    methods = {"hp-act": "shipped:hp-act"}
    start = time.perf_counter()
    seed = seeds[0] if len(seeds) == 1 else seeds
    one = evaluate(methods, out / "eval-1", cases=cases, seed=seed, progress=False, profile=profile)
    wall_1 = time.perf_counter() - start
    times["submit"].clear(), times["result"].clear(), times["values"].clear()
    start = time.perf_counter()
    two = evaluate(methods, out / "eval-2", cases=cases, seed=seed, progress=False, profile=profile, workers=2)
    wall_2 = time.perf_counter() - start
    same = attempts(out / "eval-1") == attempts(out / "eval-2")
    refs = sorted(times["result"], key=lambda r: times["submit"][r])   # in the order they were sent
    trips = [times["result"][r] - times["submit"][r] - times["values"][r].wall_s for r in refs]
    walls_2 = [times["values"][r].wall_s for r in refs]
    return {"wall_1": wall_1, "wall_2": wall_2, "speedup": wall_1 / wall_2, "same_records": same,
            "episodes_1": episode_walls(out / "eval-1"), "episodes_2": walls_2, "round_trip_extra": trips,
            "complete": one.complete and two.complete, "attempts": len(attempts(out / "eval-1"))}


def bench_collect(out: Path, episodes: int) -> dict:
    from harvest_bt.learning.collection.collect import collect

    result = {}
    for workers in (1, 2):
        root = out / f"collect-{workers}"
        shutil.rmtree(root, ignore_errors=True)
        start = time.perf_counter()
        report = collect(root, episodes, seed=0, progress=False, detector={"type": "ground_truth"}, workers=workers)
        result[workers] = {"wall": time.perf_counter() - start, "tries": report.tries, "kept": report.kept,
                           "frames": report.frames, "per_try": report.episodes_s,
                           "log": [{k: v for k, v in json.loads(line).items() if k != "wall_s"}
                                   for line in (root / "collect_log.jsonl").read_text().splitlines()]}
    return {"wall_1": result[1]["wall"], "wall_2": result[2]["wall"], "speedup": result[1]["wall"] / result[2]["wall"],
            "same_log": result[1]["log"] == result[2]["log"], "frames": (result[1]["frames"], result[2]["frames"]),
            "tries": result[1]["tries"], "per_try_1": result[1]["per_try"], "per_try_2": result[2]["per_try"]}


def ray_start() -> float:
    from harvest_bt.learning.workers import WorkerPool

    start = time.perf_counter()
    with WorkerPool(2):
        opened = time.perf_counter() - start
    return opened


def on_paper(per_episode_s: float, episodes: int, cores: int, start_s: float, first_extra_s: float,
             trip_s: float) -> float:
    """Wall time of ``episodes`` episodes spread over ``cores`` workers (whole rounds of them)."""
    rounds = -(-episodes // cores)
    return start_s + first_extra_s + rounds * (per_episode_s + trip_s)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/bench-workers")
    parser.add_argument("--collect-episodes", type=int, default=20, help="0: no collection")
    parser.add_argument("--cases", type=int, default=25, help="the evaluation's cases")
    parser.add_argument("--seed", default="0", help="the evaluation's seeds (as eval --seed)")
    parser.add_argument("--detector", choices=("profile", "ground_truth"), default="profile",
                        help="the evaluation's detector: the sim profile's (learned) or the renderer's ground truth")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    times = timed_pool()
    start_s = ray_start()
    from harvest_bt.learning.evaluation.evaluate import parse_seeds

    ev = bench_eval(out, times, args.detector, args.cases, parse_seeds(args.seed))
    co = bench_collect(out, args.collect_episodes) if args.collect_episodes else None
    steady_1 = statistics.mean(ev["episodes_1"][1:])          # in process, after the first episode
    steady_2 = statistics.mean(ev["episodes_2"][2:] or ev["episodes_2"])   # on a worker (one core), after its first
    first_extra = max(ev["episodes_2"][:2]) - steady_2
    trip = statistics.median(ev["round_trip_extra"])
    per_episode_attempts = ev["attempts"] / len(ev["episodes_1"])
    # on N cores: N one-core workers, each episode as long as on a worker here
    eval_100 = {c: on_paper(steady_2, math.ceil(100 / per_episode_attempts), c, start_s, first_extra, trip)
                for c in (8, 64)}
    summary = {"detector": args.detector, "ray_start_s": start_s, "eval": ev, "collect": co,
               "first_episode_extra_s": first_extra, "round_trip_extra_median_s": trip,
               "overhead_share": trip / statistics.mean(ev["episodes_2"]), "on_paper": {"eval_100_s": eval_100}}
    detector = "learned detector" if args.detector == "profile" else "ground-truth detector"
    print(f"eval, {args.cases} cases, seed {args.seed} (hp-act, {detector}): {ev['wall_1']:.1f} s in process, "
          f"{ev['wall_2']:.1f} s on "
          f"2 workers: {ev['speedup']:.2f}×; records {'identical' if ev['same_records'] else 'DIFFERENT'}")
    print(f"Ray start (2 local workers): {start_s:.1f} s; first episode on a fresh worker: +{first_extra:.1f} s; "
          f"per-task round trip beyond the episode: {trip * 1000:.0f} ms median "
          f"({100 * summary['overhead_share']:.2f} % of an episode's {statistics.mean(ev['episodes_2']):.1f} s)")
    print(f"episode (steady): {steady_1:.1f} s in process, {steady_2:.1f} s on a worker")
    print("on paper: 100-case evaluation " + ", ".join(f"{c} cores {v:.0f} s" for c, v in eval_100.items()))
    if co is not None:
        per_try = statistics.mean(co["per_try_2"][2:] or co["per_try_2"])
        collect_1000 = {c: on_paper(per_try, int(1000 * co["tries"] / args.collect_episodes), c, start_s,
                                    first_extra, trip) for c in (8, 64)}
        summary["on_paper"]["collect_1000_s"] = collect_1000
        print(f"collect, {args.collect_episodes} episodes ({co['tries']} tries): {co['wall_1']:.1f} s in process, "
              f"{co['wall_2']:.1f} s on 2 workers: {co['speedup']:.2f}×; logs "
              f"{'identical' if co['same_log'] else 'DIFFERENT'}, frames {co['frames']}; a try on a worker "
              f"{per_try:.1f} s; on paper, 1,000 demonstrations: "
              + ", ".join(f"{c} cores {v / 60:.0f} min" for c, v in collect_1000.items()))
    (out / "bench_workers.json").write_text(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
