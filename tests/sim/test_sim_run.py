"""The harvest tree end to end on the MuJoCo canopy: the scripted demonstrator through Ruckig-smoothed
Pinocchio IK, ground-truth detection, scoring by the referee, and the trace checked for limits."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import sim_profile
from harvest_bt.run import run_tree
from harvest_bt.trace import check_limits


def sim_run(library, tmp_path, layout="moderate", seed=None, **params):
    # the scripted demonstrator, not the shipped ACT
    profile = sim_profile(policy={"type": "demonstrator"}, layout=layout)
    drivers = profile.build(seed=seed)
    report = run_tree(library, "harvest", drivers, out_dir=tmp_path, overrides=params)
    assert report.error is None, report.error
    return report, drivers


def test_two_attempts_harvest_and_the_trace_stays_within_the_joint_limits(library, tmp_path):
    report, drivers = sim_run(library, tmp_path, max_attempts=2)
    assert len(report.attempts) == 2
    assert [a["success"] for a in report.attempts] == [True, True], report.attempts
    world = drivers.extras["world"]
    assert sorted(world.fruits_in_bin()) == sorted(a["fruit_id"] for a in report.attempts)
    for a in report.attempts:
        assert a["approach"] and 0 < a["cycle_time_s"] < 20
    trace = dict(np.load(tmp_path / "trace.npz"))
    assert len(trace["t"]) > 100 and np.all(np.diff(trace["t"]) > 0)
    assert check_limits(trace) == []
    # the dumps of a sim run
    for name in ("ticks.jsonl", "attempts.json", "summary.json", "replay.html"):
        assert (tmp_path / name).is_file()
    assert len(list((tmp_path / "overlays").glob("query_*.png"))) >= 2
    assert json.loads((tmp_path / "summary.json").read_text())["fruits_left"] == sorted(world.fruits_attached())


def test_the_same_seed_gives_the_same_attempts(library, tmp_path):
    a, _ = sim_run(library, tmp_path / "a", seed=5, max_attempts=1)
    b, _ = sim_run(library, tmp_path / "b", seed=5, max_attempts=1)
    assert a.attempts == b.attempts


def test_the_readme_run_sees_with_the_shipped_learned_detector(tmp_path, capsys):
    """`harvest-bt run harvest` as a newcomer runs it (one attempt): the sim profile's default eye is
    the shipped Mask R-CNN, the output says so, and the attempt it schedules from the model's
    detections is scored on the fruit the referee finds at the selected harvest point."""
    from harvest_bt.cli import main
    from harvest_bt.drivers.profiles import load_profile

    assert load_profile("sim").config["detector"] == {"type": "learned", "checkpoint": "shipped:hp-detector"}
    assert main(["run", "harvest", "--set", "max_attempts=1", "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert "detector: learned (shipped:hp-detector, mobilenet_v3_large_fpn, cpu) (LearnedDetector)" in printed
    [attempt] = json.loads((tmp_path / "attempts.json").read_text())
    assert attempt["fruit_id"] is not None and attempt["approach"], attempt
    assert len(list((tmp_path / "overlays").glob("query_*.png"))) >= 1


@pytest.mark.slow
@pytest.mark.parametrize("layout", ["sparse", "moderate", "dense", "clustered"])
def test_the_presets_are_harvested_with_at_least_90_percent_success(library, tmp_path, layout):
    report, _ = sim_run(library, tmp_path, layout=layout)
    assert report.attempts and report.summary["success_rate"] >= 0.9, report.attempts


class ExplodingAfterOneChunk:
    """The scripted demonstrator for one chunk, then a NaN chunk, then an exception."""

    name = "faulty"

    def __init__(self, inner):
        self.inner, self.calls = inner, 0

    def reset(self):
        self.inner.reset()

    def predict(self, rgb, x_t, e_t):
        self.calls += 1
        if self.calls == 2:
            return np.full((100, 7), np.nan)
        if self.calls > 2:
            raise RuntimeError("policy crashed")
        return self.inner.predict(rgb, x_t, e_t)


def test_a_nan_chunk_fails_the_attempt_and_a_crash_halts_with_the_arm_at_rest(library, tmp_path):
    profile = sim_profile(policy={"type": "demonstrator"})  # the scripted one, not the shipped ACT
    drivers = profile.build()
    drivers.policy = ExplodingAfterOneChunk(drivers.policy)
    report = run_tree(library, "harvest", drivers, out_dir=tmp_path)
    assert report.attempts[0]["failure_reason"] == "policy returned NaN/inf actions"
    assert report.error is not None and report.error.path.endswith("/Cycle/QueryPolicy")
    # the attempt the crash cut short is recorded, as a failure whose reason is the fault
    assert len(report.attempts) == 2 and report.attempts[1]["attempt"] == 2
    assert report.attempts[1]["failure_reason"].startswith("fault: tree 'harvest': node 'harvest/")
    assert report.attempts[1]["failure_reason"].endswith("RuntimeError: policy crashed")
    assert drivers.arm.stopped
    assert np.abs(drivers.arm.joint_velocities()).max() < 0.05
    assert check_limits(dict(np.load(tmp_path / "trace.npz"))) == []
