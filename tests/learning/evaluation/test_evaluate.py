"""The evaluation command's core (harvest_bt.learning.evaluation.evaluate): cases, the tables and plots it
writes, failed methods."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import pytest

from conftest import sim_profile
from harvest_bt.learning.evaluation import evaluate as ev
from harvest_bt.learning.evaluation import tables as tb
from harvest_bt.metrics import summarise


class CrashingPolicy:
    """A policy that raises on its first query (a policy bug met mid-run)."""

    name = "crashing"

    def reset(self) -> None:
        pass

    def predict(self, rgb, x_t, e_t):
        raise RuntimeError("boom in predict\nsecond line of the message")


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory):
    """One short evaluation on the sim (~10 s): the demonstrator for 3 cases, a checkpoint that does
    not exist, and a policy that raises inside the tree."""
    from harvest_bt import session as session_module  # where the evaluation makes its policies

    real = session_module.make_policy

    def make_policy(config, control_rate, seed, demonstrator=None):
        if config.get("checkpoint") == "crashing-policy":
            return CrashingPolicy()
        return real(config, control_rate, seed, demonstrator)

    mp = pytest.MonkeyPatch()
    mp.setattr(session_module, "make_policy", make_policy)
    out = tmp_path_factory.mktemp("eval")
    try:
        report = ev.evaluate({"demonstrator": None, "missing": str(out / "no-such-checkpoint"),
                              "crashy": "crashing-policy"}, out, cases=3, seed=0, progress=False,
                             profile=sim_profile())
    finally:
        mp.undo()
    return report, out


def _attempts(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def test_demonstrator_cases_and_tables(evaluated):
    report, out = evaluated
    logged = _attempts(out / "demonstrator" / "attempts.jsonl")
    assert len(logged) == 3
    assert all(a["method"] == "demonstrator" and a["layout"] in ev.EVAL_LAYOUTS and a["round"] == 0 for a in logged)
    expected = summarise(logged)
    assert report.summaries["demonstrator"] == expected
    assert not report.methods["demonstrator"].failed

    table1 = json.loads((out / "table1.json").read_text())
    row = next(r for r in table1["methods"] if r["method"] == "demonstrator")
    assert row["status"] == "complete" and row["attempts"] == 3
    for key in ("success_rate", "approach_rate", "mean_cycle_time_s", "failure_reasons", "successes"):
        assert row[key] == expected[key]
    rows = list(csv.DictReader((out / "table1.csv").open()))
    assert [r["method"] for r in rows] == ["demonstrator", "missing", "crashy"]
    assert float(rows[0]["success_rate"]) == pytest.approx(expected["success_rate"])
    md = (out / "table1.md").read_text()
    assert f"| demonstrator | {tb.fmt_pct(expected['success_rate'])} | {tb.fmt_interval(expected['success_ci95'])} | " \
           f"{tb.fmt_pct(expected['approach_rate'])} | " \
           f"{tb.fmt_s(expected['mean_cycle_time_s'])} | 3 |" in md

    table2 = json.loads((out / "table2.json").read_text())
    bins = [r for r in table2["rows"] if r["method"] == "demonstrator"]
    assert [b["attempts"] for b in bins] == [b["attempts"] for b in expected["by_occlusion"]]
    assert [b["success_rate"] for b in bins] == [b["success_rate"] for b in expected["by_occlusion"]]
    assert len(list(csv.DictReader((out / "table2.csv").open()))) == 3 * 4
    assert "φ ∈ [0.75, 1.00]" in (out / "table2.md").read_text()
    for name in ("table1.png", "table2.png"):
        image = cv2.imread(str(out / name))
        assert image is not None and image.shape[2] == 3
    episodes = _attempts(out / "demonstrator" / "episodes.jsonl")
    assert sum(e["attempts"] for e in episodes) == 3 and episodes[0]["layout"] == "sparse"
    assert json.loads((out / "eval.json").read_text())["status"]["demonstrator"]["attempts"] == 3


def test_missing_checkpoint_is_a_failed_row(evaluated):
    report, out = evaluated
    m = report.methods["missing"]
    assert m.failed and "\n" not in m.error and "no-such-checkpoint" in m.error
    assert m.attempts == []
    md = (out / "table1.md").read_text()
    line = next(l for l in md.splitlines() if l.startswith("| missing |"))
    assert "failed: " in line
    row = next(r for r in json.loads((out / "table1.json").read_text())["methods"] if r["method"] == "missing")
    assert row["status"] == "failed" and row["error"] == m.error


def test_crash_inside_the_tree_is_a_failed_row(evaluated):
    report, out = evaluated
    m = report.methods["crashy"]
    assert m.failed and "\n" not in m.error and "boom in predict" in m.error
    assert "failed: " in next(l for l in (out / "table1.md").read_text().splitlines() if l.startswith("| crashy |"))
    assert len(report.methods["demonstrator"].attempts) == 3  # the others still ran
    assert not report.complete


def test_parsing():
    assert ev.parse_methods("hp-act=runs/train-hp-act, act-rgb=runs/a,demonstrator") == {
        "hp-act": "runs/train-hp-act", "act-rgb": "runs/a", "demonstrator": None}
    # a bare name: the shipped checkpoint of that name (or a folder of that name when there is one)
    assert ev.parse_methods("hp-act,act-rgb") == {"hp-act": "shipped:hp-act", "act-rgb": "shipped:act-rgb"}
    assert ev.policy_config("shipped:hp-act") == {"type": "act", "checkpoint": "shipped:hp-act"}
    with pytest.raises(ValueError):
        ev.parse_methods("a=x,a=y")
    with pytest.raises(ValueError):
        ev.parse_methods("a=")


def test_plan_is_reproducible_and_rounds_differ():
    plan = ev.episode_plan(7, max_rounds=3)
    assert [p["layout"] for p in plan[:4]] == list(ev.EVAL_LAYOUTS) and len(plan) == 12
    assert plan == ev.episode_plan(7, max_rounds=3)
    seeds = {p["round"]: p["noise_seed"] for p in plan}
    assert seeds[0] == 7 and len(set(seeds.values())) == 3
    assert {p["variant"] for p in plan} == {7} and {p["variant"] for p in ev.episode_plan(0, 2)} == {0}


def test_several_seeds_pool_their_layouts_round_by_round():
    plan = ev.episode_plan([0, 2, 5], max_rounds=2)
    assert len(plan) == 24
    assert [p["variant"] for p in plan[:12]] == [0] * 4 + [2] * 4 + [5] * 4  # round 0: every seed's layouts
    assert [p["layout"] for p in plan[4:8]] == list(ev.EVAL_LAYOUTS)
    assert {p["round"] for p in plan[12:]} == {1}
    assert plan[:4] == ev.episode_plan(0, max_rounds=1)                       # seed 0 alone: the presets
    assert plan[4]["noise_seed"] == 2 and plan[12]["noise_seed"] == ev.round_seed(0, 1)
    assert ev.parse_seeds("0") == [0] and ev.parse_seeds("0,2,6-8") == [0, 2, 6, 7, 8]
    for bad, msg in (("x", "is not a seed"), ("3-1", "empty"), ("1,1", "repeats"), ("1,", "is not a seed")):
        with pytest.raises(ValueError, match=msg):
            ev.parse_seeds(bad)


def test_eval_command_refuses_a_bad_seed_in_one_line(tmp_path, capsys):
    from harvest_bt.cli import main

    assert main(["eval", "--methods", "demonstrator", "--seed", "1-x", "--out", str(tmp_path / "e")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "'1-x' is not a seed" in err


def test_layout_sets_and_named_layouts():
    assert ev.parse_layouts("protocol") == ev.EVAL_LAYOUTS
    assert ev.parse_layouts("occlusion") == ev.OCCLUSION_LAYOUTS
    assert ev.parse_layouts("dense, occlusion-3") == ("dense", "occlusion-3")
    with pytest.raises(ValueError, match="unknown layout 'jungle'"):
        ev.parse_layouts("dense,jungle")
    with pytest.raises(ValueError, match="repeats"):
        ev.parse_layouts("dense,dense")
    plan = ev.episode_plan([0, 1], max_rounds=1, layouts=ev.OCCLUSION_LAYOUTS)
    assert [(p["layout"], p["variant"]) for p in plan] == [(n, s) for s in (0, 1) for n in ev.OCCLUSION_LAYOUTS]


def test_eval_runs_on_the_occlusion_layouts(tmp_path):
    report = ev.evaluate({"demonstrator": None}, tmp_path, cases=2, layouts=("occlusion-3",), progress=False,
                         profile=sim_profile())
    attempts = report.methods["demonstrator"].attempts
    assert len(attempts) == 2 and {a["layout"] for a in attempts} == {"occlusion-3"}
    assert json.loads((tmp_path / "eval.json").read_text())["layouts"] == ["occlusion-3"]
    assert json.loads((tmp_path / "table2.json").read_text())["layouts"] == ["occlusion-3"]


def test_eval_command_refuses_an_unknown_layout_in_one_line(tmp_path, capsys):
    from harvest_bt.cli import main

    assert main(["eval", "--methods", "demonstrator", "--layouts", "jungle", "--out", str(tmp_path / "e")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "unknown layout 'jungle'" in err
