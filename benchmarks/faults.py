"""What the shipped trees do about faults, measured on the same held-out cases (docs/design.md §6).

Each condition runs ``harvest``, ``harvest_no_persistence`` and ``harvest_backoff`` with the shipped
hp-act on the evaluation protocol's cases (``--seed``: the presets' variant, ``--cases`` attempts),
the sim's ground-truth detector (its dropout is one of the faults) and the faults of
:mod:`harvest_bt.drivers.faults`. A fault that halts a run ends only its episode (``keep_going``).
For every run the dumps are checked: no joint-limit or velocity violation in ``trace.npz``
(:func:`harvest_bt.trace.check_limits`), and ``ticks.jsonl``, ``attempts.json``, ``summary.json``
and ``trace.npz`` all present and readable. Writes ``faults.md`` and ``faults.json`` into ``--out``;
run the same command again after a stop and the cells already measured (same cases, seed and
condition settings) are kept.

    python benchmarks/faults.py [--cases 25] [--seed 0] [--out runs/faults] [--conditions NAME,...]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

TREES = ("harvest", "harvest_no_persistence", "harvest_backoff")
GROUND_TRUTH = {"type": "ground_truth"}  # 1 px noise, 5 % dropout: the sim's ground truth, degraded
#: condition → the sim config entries it sets (merged into the profile's, one level deep)
CONDITIONS: dict[str, dict[str, Any]] = {
    "none (dropout 0.05)": {},
    "detector dropout 0.3": {"detector": {"dropout": 0.3}},
    "detector dropout 0.5": {"detector": {"dropout": 0.5}},
    "lost frames 0.1": {"lost_frame_rate": 0.1},
    "lost frames 0.3": {"lost_frame_rate": 0.3},
    "depth holes doubled": {"camera": {"edge_holes": 4}},
    "policy NaN once per attempt": {"faults": {"policy_nan": True}},
    "arm raises mid-motion": {"faults": {"arm_raises_at": 400}},
    "camera stops delivering": {"faults": {"camera_stops_after": 6}},  # mid-episode: ~2 frames an attempt
}
DUMPS = ("ticks.jsonl", "attempts.json", "summary.json", "trace.npz")


def fault_profile(condition: dict[str, Any]):
    """The sim profile on the faults backend with the condition's entries."""
    from harvest_bt.drivers.profiles import load_profile

    sim = load_profile("sim")
    profile = replace(sim, name="sim+faults", backend="harvest_bt.drivers.faults:build")
    return profile.with_config({"detector": GROUND_TRUTH}).with_config(condition, merge=True)


def check_dumps(method_dir: Path) -> dict[str, Any]:
    """Limit violations and unreadable or missing dumps over every episode's run directory."""
    from harvest_bt.trace import check_limits

    runs = sorted(p for p in (method_dir / "runs").iterdir() if p.is_dir())
    violations, bad = [], []
    for run in runs:
        for name in DUMPS:
            path = run / name
            try:
                if name == "trace.npz":
                    violations += [f"{run.name}: {v}" for v in check_limits(dict(np.load(path)))]
                elif name == "ticks.jsonl":
                    [json.loads(line) for line in path.read_text().splitlines()]
                else:
                    json.loads(path.read_text())
            except (OSError, ValueError) as exc:
                bad.append(f"{run.name}/{name}: {exc}")
    return {"runs": len(runs), "violations": violations, "bad_dumps": bad}


def measure(name: str, condition: dict[str, Any], tree: str, cases: int, seed: int, out: Path) -> dict[str, Any]:
    from harvest_bt.learning.evaluation.evaluate import evaluate

    t0 = time.perf_counter()
    report = evaluate({"hp-act": "shipped:hp-act"}, out, cases=cases, seed=seed, tree=tree,
                      profile=fault_profile(condition), dumps=True, progress=False, keep_going=True)
    method = report.methods["hp-act"]
    s = method.summary
    faults = [e["fault"] for e in method.episodes if e.get("fault")]
    ends = Counter(end_kind(e) for e in method.episodes)
    return {"condition": name, "tree": tree, "cases": cases, "seed": seed, "attempts": s["attempts"], "successes": s["successes"],
            "success_rate": s["success_rate"], "success_ci": s["success_ci95"],
            "approach_rate": s["approach_rate"], "failures": s["failure_reasons"],
            "episodes": len(method.episodes), "faults": len(faults), "ends": dict(ends),
            "crashed": method.error, "interrupted": report.interrupted, "wall_s": round(time.perf_counter() - t0, 1),
            **check_dumps(out / "hp-act")}


def end_kind(episode: dict[str, Any]) -> str:
    """How an episode ended, in a few words: "fault", "camera gone", "no candidates", "cases reached"
    (the evaluation's attempts were all made), "budget" (the episode's time)."""
    reason = str(episode.get("end_reason") or "")
    if episode.get("fault") or reason.startswith("fault"):
        return "fault"
    if "lost frame" in reason:
        return "camera gone"
    if reason.startswith("cases reached") or reason.startswith("attempt budget"):
        return "cases reached"
    if "budget" in reason or "enough" in reason:
        return "budget"
    return reason.split(":")[0] or "?"


def pct(x: float | None) -> str:
    return "—" if x is None else f"{100 * x:.0f} %"


def markdown(rows: list[dict[str, Any]], cases: int, seed: int) -> str:
    lines = [f"# Faults: shipped hp-act, ground-truth detector, {cases} cases per cell (`--seed {seed}`)", "",
             "Success (successes/attempts, 95 % interval) · approach; the last column: runs whose trace "
             "stayed within the joint limits and whose dumps are all present and readable.", "",
             "| condition | " + " | ".join(f"`{t}`" for t in TREES) + " | episodes ended by | runs clean |",
             "|---|" + ":-:|" * len(TREES) + "---|:-:|"]
    for name in dict.fromkeys(r["condition"] for r in rows):
        cells, clean, total, ends = [], 0, 0, Counter()
        for tree in TREES:
            r = next((r for r in rows if r["condition"] == name and r["tree"] == tree), None)
            if r is None:
                cells.append("—")
                continue
            ci = r["success_ci"]
            interval = f", {100 * ci[0]:.0f}–{100 * ci[1]:.0f}" if ci else ""
            cells.append(f"{pct(r['success_rate'])} ({r['successes']}/{r['attempts']}{interval}) · "
                         f"{pct(r['approach_rate'])}")
            total += r["runs"]
            ends.update(r["ends"])
            clean += r["runs"] - len({v.split(':')[0] for v in r["violations"] + r["bad_dumps"]})
        ended = ", ".join(f"{kind} ×{n}" for kind, n in ends.most_common())
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {ended} | {clean}/{total} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cases", type=int, default=25)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="runs/faults")
    parser.add_argument("--conditions", default=None, help="comma-separated condition names (default: all)")
    args = parser.parse_args()
    names = list(CONDITIONS) if args.conditions is None else [n.strip() for n in args.conditions.split(",")]
    unknown = [n for n in names if n not in CONDITIONS]
    if unknown:
        raise SystemExit(f"unknown condition(s) {unknown}; known: {', '.join(CONDITIONS)}")
    out = Path(args.out)
    results = out / "faults.json"
    # resumable: the cells already measured to the end (same cases and seed) are kept
    rows = [r for r in (json.loads(results.read_text()) if results.exists() else [])
            if r.get("interrupted") is False and (r.get("cases"), r.get("seed")) == (args.cases, args.seed)]
    for name in names:
        for tree in TREES:
            if any(r["condition"] == name and r["tree"] == tree and r.get("config") == CONDITIONS[name] for r in rows):
                continue  # measured with this condition's settings already
            rows = [r for r in rows if not (r["condition"] == name and r["tree"] == tree)]
            cell = out / f"{list(CONDITIONS).index(name)}" / tree
            shutil.rmtree(cell, ignore_errors=True)  # a cell cut short is measured again from its start
            row = measure(name, CONDITIONS[name], tree, args.cases, args.seed, cell)
            if row["interrupted"]:
                raise SystemExit(f"interrupted during {name} / {tree}; run the same command to go on")
            rows.append(dict(row, config=CONDITIONS[name]))
            print(f"{name} / {tree}: {row['successes']}/{row['attempts']} successes, {row['faults']} fault(s), "
                  f"{len(row['violations'])} limit violation(s), {len(row['bad_dumps'])} bad dump(s), "
                  f"{row['wall_s']} s", flush=True)
            results.write_text(json.dumps(rows, indent=1))
    rows.sort(key=lambda r: (list(CONDITIONS).index(r["condition"]), TREES.index(r["tree"])))
    (out / "faults.md").write_text(markdown(rows, args.cases, args.seed))
    print(markdown(rows, args.cases, args.seed))


if __name__ == "__main__":
    main()
