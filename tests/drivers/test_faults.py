"""The injected faults (harvest_bt.drivers.faults) and what the harvest tree does about each: a NaN
chunk fails its attempt, an arm adapter that raises halts the run with the arm stopped and the
attempt recorded, a camera that stops ends the episode cleanly; the evaluation can keep going."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from conftest import sim_profile
from harvest_bt.run import run_tree
from harvest_bt.trace import check_limits


def faulty(**faults):
    profile = sim_profile(policy={"type": "demonstrator"})
    return replace(profile, backend="harvest_bt.drivers.faults:build").with_config({"faults": faults})


def test_a_nan_chunk_fails_each_attempt_and_the_episode_goes_on(library, tmp_path):
    drivers = faulty(policy_nan=True).build()
    report = run_tree(library, "harvest", drivers, out_dir=tmp_path, overrides={"max_attempts": 2})
    assert report.error is None and len(report.attempts) == 2
    assert [a["failure_reason"] for a in report.attempts] == ["policy returned NaN/inf actions"] * 2


def test_an_arm_that_raises_halts_with_the_arm_stopped_and_the_attempt_recorded(library, tmp_path):
    drivers = faulty(arm_raises_at=300).build()
    report = run_tree(library, "harvest", drivers, out_dir=tmp_path)
    assert type(report.error.error).__name__ == "ConnectionError"
    [attempt] = report.attempts
    assert attempt["failure_reason"].startswith("fault: ") and "connection lost at joint command 300" in attempt["failure_reason"]
    assert np.abs(drivers.arm.joint_velocities()).max() < 0.05
    assert check_limits(dict(np.load(tmp_path / "trace.npz"))) == []


def test_a_camera_that_stops_ends_the_episode_cleanly(library):
    drivers = faulty(camera_stops_after=0).build()
    report = run_tree(library, "harvest", drivers)
    assert report.error is None and report.attempts == []
    assert report.end_reason == "stopped: lost frame: the camera returned no image (5 in a row)"


def test_the_faults_are_checked_like_any_config():
    with pytest.raises(ValueError, match="config.faults: unknown key 'arm_raise_at' \\(did you mean 'arm_raises_at'"):
        faulty(arm_raise_at=3).check()


def test_the_evaluation_keeps_going_past_a_fault(tmp_path):
    from harvest_bt.learning.evaluation.evaluate import evaluate

    report = evaluate({"demonstrator": None}, tmp_path, cases=2, progress=False, profile=faulty(arm_raises_at=300),
                      keep_going=True)
    method = report.methods["demonstrator"]
    assert not method.failed and len(method.attempts) == 2
    assert all(e.get("fault", "").startswith("fault on ") for e in method.episodes)
