"""Scripted scenarios: the shipped trees driven to completion on the mock drivers.

Detections are scripted by detection-call index (every Detect counts: the attempt's selection scan
is call 0 of a one-fruit scene, then one call per policy cycle), so the persistence steps are hit
exactly. Each scenario checks what the paper's Algorithm 1 says must happen.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import PROFILE_PARAMS, mock_drivers
from harvest_bt.run import run_tree

TREES = ["harvest", "harvest_no_persistence", "harvest_backoff", "harvest_retry", "harvest_fixed_order"]
ONE_FRUIT = [{"id": 1, "centre": [0.70, 0.12, 0.50]}]
# 2 cm per cycle of k = 10 (about 18 cycles per approach, so the budget is raised): slow enough that
# the target's mask still overlaps M̂ (eq. 10) after a three-cycle hold with the camera moving in.
SLOW_POLICY = {"chunk_size": 100, "step": 0.002}
SLOW_PARAMS = {"attempt_budget": 30.0}


def run(library, tree, tmp_path=None, params=None, **scene):
    scene.setdefault("leaves", [] if "fruits" in scene else None)
    if scene.get("policy") is SLOW_POLICY:
        params = dict(SLOW_PARAMS, **(params or {}))
    drivers = mock_drivers(**scene)
    report = run_tree(library, tree, drivers, out_dir=tmp_path, overrides=dict(PROFILE_PARAMS, **(params or {})))
    assert report.error is None, report.error
    return report, drivers


def writes(tmp_path, key):
    """(tick, value, writer) of every write of ``key`` in ticks.jsonl."""
    out = []
    for line in (tmp_path / "ticks.jsonl").read_text().splitlines():
        record = json.loads(line)
        out += [(record["tick"], a["value"], a["by"]) for a in record["activity"] if a["key"] == key]
    return out


@pytest.mark.parametrize("tree", TREES)
def test_every_tree_harvests_the_default_scene(library, tree):
    report, drivers = run(library, tree)
    scene = drivers.extras["scene"]
    assert report.result.status.name == "SUCCESS"
    assert report.attempts, "no attempt was made"
    binned = {f.id for f in scene.fruits if f.in_bin}
    assert binned == {a["fruit_id"] for a in report.attempts if a["success"]}
    assert binned == ({1, 2, 3} if tree == "harvest_fixed_order" else {1, 2, 3, 4})


def test_fixed_order_never_sees_the_fruit_hidden_at_the_first_scan(library):
    replanned, _ = run(library, "harvest")
    fixed, _ = run(library, "harvest_fixed_order")
    assert 4 in [a["fruit_id"] for a in replanned.attempts]
    assert 4 not in [a["fruit_id"] for a in fixed.attempts]
    assert fixed.end_reason == "plan exhausted" and replanned.end_reason == "no candidates"


def test_target_missed_three_cycles_is_held_and_the_attempt_continues(library, tmp_path):
    report, _ = run(library, "harvest", tmp_path, fruits=ONE_FRUIT, dropouts={1: [2, 3, 4]}, policy=SLOW_POLICY)
    assert [a["success"] for a in report.attempts] == [True]
    valid = [v for _, v, by in writes(tmp_path, "/target/valid") if by.endswith("TrackTarget")]
    conf = [v for _, v, by in writes(tmp_path, "/target/confidence") if by.endswith("TrackTarget")]
    lost = [v for _, v, by in writes(tmp_path, "/target/n_lost") if by.endswith("TrackTarget")]
    # cycle 1 matched, cycles 2-4 held (stale, decayed confidence), cycle 5 matched again
    assert valid[:5] == [True, False, False, False, True]
    assert lost[:5] == [0, 1, 2, 3, 0]
    assert conf[1:4] == pytest.approx([0.9 * 0.8, 0.9 * 0.8 ** 2, 0.9 * 0.8 ** 3], rel=1e-5)
    assert conf[4] == pytest.approx(0.9)
    # while held, P_hat does not move
    p_hat = [np.array(v) for _, v, by in writes(tmp_path, "/target/P_hat") if by.endswith("TrackTarget")]
    assert np.allclose(p_hat[1], p_hat[3])


def test_target_missed_beyond_T_max_aborts_retracts_and_reschedules(library, tmp_path):
    two = ONE_FRUIT + [{"id": 2, "centre": [0.72, -0.10, 0.42]}]
    report, drivers = run(library, "harvest", tmp_path, fruits=two, policy=SLOW_POLICY,
                          dropouts={1: list(range(2, 9)), 2: []})
    first = report.attempts[0]
    assert first["fruit_id"] == 1 and not first["success"]
    assert first["failure_reason"].startswith("target lost")
    # T_max = 5: misses at calls 2..7 -> the sixth miss aborts
    lost = [v for _, v, by in writes(tmp_path, "/target/n_lost") if by.endswith("TrackTarget")][:7]
    assert lost == [0, 1, 2, 3, 4, 5, 6]
    # the episode goes on: both fruits end in the bin, fruit 1 on a later attempt
    assert {a["fruit_id"] for a in report.attempts if a["success"]} == {1, 2}
    assert len(report.attempts) == 3


def test_neighbour_overlapping_but_5cm_away_is_not_matched(library, tmp_path):
    fruits = [{"id": 1, "centre": [0.70, 0.00, 0.50]}, {"id": 2, "centre": [0.74, 0.03, 0.50]}]
    report, _ = run(library, "harvest", tmp_path, fruits=fruits, policy=SLOW_POLICY, dropouts={1: [2]})
    target = report.attempts[0]["fruit_id"]
    assert target == 1
    valid = [v for _, v, by in writes(tmp_path, "/target/valid") if by.endswith("TrackTarget")]
    assert valid[:3] == [True, False, True]  # the neighbour did not stand in for the missed target
    assert report.attempts[0]["success"]


def test_no_candidates_ends_the_episode(library):
    report, _ = run(library, "harvest", fruits=[])
    assert report.result.status.name == "SUCCESS"
    assert report.attempts == [] and report.end_reason == "no candidates"


def test_variants_differ_on_the_same_scenario(library):
    """Two missed cycles: persistence rides through, the ablation aborts at the first miss."""
    scene = dict(fruits=ONE_FRUIT, dropouts={1: [2, 3]}, policy=SLOW_POLICY)
    held, _ = run(library, "harvest", **scene)
    ablation, _ = run(library, "harvest_no_persistence", **scene)
    assert [a["success"] for a in held.attempts] == [True]
    assert not ablation.attempts[0]["success"]
    assert ablation.attempts[0]["failure_reason"].startswith("target lost: 1 misses > T_max = 0")

    # Six missed cycles: harvest aborts; back-off-and-rescan and retry find the target again in the
    # rescan that follows (call 8) and finish the same attempt.
    long_miss = dict(fruits=ONE_FRUIT, dropouts={1: list(range(2, 8))}, policy=SLOW_POLICY)
    plain, _ = run(library, "harvest", **long_miss)
    backoff, _ = run(library, "harvest_backoff", **long_miss)
    retry, _ = run(library, "harvest_retry", **long_miss)
    assert not plain.attempts[0]["success"]
    assert [a["success"] for a in backoff.attempts] == [True]
    assert [a["success"] for a in retry.attempts] == [True]


@pytest.mark.parametrize("tree", TREES)
def test_a_lost_frame_in_the_scan_is_captured_again_and_the_harvest_goes_on(library, tree):
    """Capture 0 is the first scan's frame: losing it costs one tick, not the episode."""
    report, drivers = run(library, tree, lost_frames=[0, 1])
    unbroken, _ = run(library, tree)
    assert report.end_reason == unbroken.end_reason in ("no candidates", "plan exhausted")
    assert [a["fruit_id"] for a in report.attempts] == [a["fruit_id"] for a in unbroken.attempts]
    assert all(a["success"] for a in report.attempts), report.attempts


def test_a_camera_that_is_gone_ends_the_episode_with_the_reason(library):
    report, _ = run(library, "harvest", lost_frames=list(range(100)))
    assert report.attempts == []
    assert report.end_reason == "stopped: lost frame: the camera returned no image (5 in a row)"
    report, _ = run(library, "harvest", params={"lost_frames": 2}, lost_frames=list(range(100)))
    assert report.end_reason.endswith("(2 in a row)")
