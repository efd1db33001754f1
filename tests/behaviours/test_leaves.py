"""Leaves one at a time against mock drivers: faults end in FAILURE with a reason, or in a stopped arm."""

from __future__ import annotations

import numpy as np
import py_trees
import pytest

from conftest import mock_drivers
from harvest_bt import blackboard as bbk
from harvest_bt.behaviours.motion import ExecuteChunk, Retract
from harvest_bt.behaviours.perception import BuildCandidates, Detect
from harvest_bt.behaviours.policy import QueryPolicy
from harvest_bt.behaviours.scheduling import Schedule
from harvest_bt.behaviours.tracking import TrackTarget

S = py_trees.common.Status


def tick(leaf):
    leaf.tick_once()
    return leaf.status


def setup(leaf, drivers):
    leaf.setup(drivers=drivers)
    return leaf


def reader(*keys):
    client = py_trees.blackboard.Client(name="test")
    for key in keys:
        client.register_key(key=key, access=py_trees.common.Access.WRITE)
    return client


def select_target(drivers):
    for leaf in (Detect("Detect"), BuildCandidates("Build"), Schedule("Schedule")):
        assert tick(setup(leaf, drivers)) == S.SUCCESS


def test_detect_fails_with_a_reason_on_a_lost_frame():
    drivers = mock_drivers(lost_frames=[0])
    leaf = setup(Detect("Detect"), drivers)
    assert tick(leaf) == S.FAILURE
    assert reader(bbk.FAILURE_REASON).get(bbk.FAILURE_REASON).startswith("lost frame")
    assert tick(leaf) == S.SUCCESS  # the next frame arrives


def test_detect_fails_with_a_reason_on_a_frame_the_detector_cannot_use():
    """A FrameError from the detector is a FAILURE like a lost frame, not a fault of the tree."""
    from harvest_bt.interfaces import FrameError

    class Refusing:
        def detect(self, frame):
            raise FrameError(f"frame at t={frame.stamp:.3f} s: the image is float32, the detector needs uint8")

    drivers = mock_drivers()
    drivers.detector = Refusing()
    leaf = setup(Detect("Detect"), drivers)
    assert tick(leaf) == S.FAILURE
    assert reader(bbk.FAILURE_REASON).get(bbk.FAILURE_REASON).startswith("bad frame: frame at t=")


def test_schedule_selects_the_least_occluded_fruit_and_stamps_the_attempt():
    drivers = mock_drivers()
    select_target(drivers)
    bb = reader(bbk.SOURCE_ID, bbk.PHI, bbk.CANDIDATES, bbk.ATTEMPT_INDEX, bbk.VALID, bbk.N_LOST)
    candidates = bb.get(bbk.CANDIDATES)
    assert bb.get(bbk.PHI) == min(c.phi for c in candidates)
    assert bb.get(bbk.ATTEMPT_INDEX) == 1 and bb.get(bbk.VALID) is True and bb.get(bbk.N_LOST) == 0


def test_schedule_fails_when_there_is_no_candidate():
    drivers = mock_drivers(fruits=[])
    for leaf in (Detect("Detect"), BuildCandidates("Build")):
        tick(setup(leaf, drivers))
    assert tick(setup(Schedule("Schedule"), drivers)) == S.FAILURE
    assert reader(bbk.END_REASON).get(bbk.END_REASON) == "no candidates"


def _candidates_with_the_best_moved_out_of_reach(drivers):
    for leaf in (Detect("Detect"), BuildCandidates("Build")):
        assert tick(setup(leaf, drivers)) == S.SUCCESS
    bb = reader(bbk.CANDIDATES)
    candidates = bb.get(bbk.CANDIDATES)
    far = min(candidates, key=lambda c: c.phi)  # what Schedule picks while it is reachable
    far.P_B = far.P_B + np.array([1.0, 0.0, 0.0])  # beyond the mock arm's workspace (x ≤ 1 m)
    bb.set(bbk.CANDIDATES, candidates)
    return candidates, far


def test_schedule_skips_a_candidate_the_arm_cannot_reach():
    drivers = mock_drivers()
    candidates, far = _candidates_with_the_best_moved_out_of_reach(drivers)
    leaf = setup(Schedule("Schedule"), drivers)
    assert tick(leaf) == S.SUCCESS
    chosen = reader(bbk.SOURCE_ID).get(bbk.SOURCE_ID)
    assert chosen != far.source_id
    assert chosen == min((c for c in candidates if c is not far), key=lambda c: c.phi).source_id
    assert "1 out of reach at" in leaf.feedback_message
    # the check is a parameter: off, eq. (8) ranks the unreachable one with the others
    drivers = mock_drivers()
    _candidates_with_the_best_moved_out_of_reach(drivers)
    drivers.motion.workspace = (np.array([5.0, 5.0, 5.0]), np.array([6.0, 6.0, 6.0]))  # nothing reachable
    leaf = setup(Schedule("Schedule", reach_check=False), drivers)
    assert tick(leaf) == S.SUCCESS and "out of reach" not in leaf.feedback_message


def test_schedule_ends_the_episode_when_every_candidate_is_out_of_reach():
    drivers = mock_drivers()
    for leaf in (Detect("Detect"), BuildCandidates("Build")):
        tick(setup(leaf, drivers))
    drivers.motion.workspace = (np.array([5.0, 5.0, 5.0]), np.array([6.0, 6.0, 6.0]))
    leaf = setup(Schedule("Schedule"), drivers)
    assert tick(leaf) == S.FAILURE
    assert reader(bbk.END_REASON).get(bbk.END_REASON) == "no candidates"
    assert "out of reach" in leaf.feedback_message


class NanPolicy:
    name = "nan"

    def reset(self):
        pass

    def predict(self, rgb, x_t, e_t):
        chunk = np.zeros((100, 7))
        chunk[3, 0] = np.nan
        return chunk


def test_query_policy_rejects_nan_chunks_and_the_arm_does_not_move():
    drivers = mock_drivers()
    drivers.policy = NanPolicy()
    select_target(drivers)
    before = drivers.motion.ee_pose().copy()
    assert tick(setup(QueryPolicy("Query"), drivers)) == S.FAILURE
    assert reader(bbk.FAILURE_REASON).get(bbk.FAILURE_REASON) == "policy returned NaN/inf actions"
    assert np.allclose(drivers.motion.ee_pose(), before)


def test_query_policy_builds_e_t_by_eq_9():
    drivers = mock_drivers()
    select_target(drivers)
    assert tick(setup(QueryPolicy("Query"), drivers)) == S.SUCCESS
    bb = reader(bbk.E_T, bbk.P_HAT, bbk.CHUNK)
    e_t, P_hat = bb.get(bbk.E_T), bb.get(bbk.P_HAT)
    p = drivers.motion.ee_pose()[:3, 3]
    assert np.allclose(e_t[:3], P_hat - p, atol=1e-6) and np.allclose(e_t[3:6], P_hat, atol=1e-6)
    assert e_t[6] == 1.0 and e_t[7] == pytest.approx(0.9)
    assert bb.get(bbk.CHUNK).shape == (100, 7)


def test_execute_chunk_runs_k_actions_one_per_tick_and_stops_the_arm_when_halted():
    drivers = mock_drivers()
    select_target(drivers)
    tick(setup(QueryPolicy("Query"), drivers))
    leaf = setup(ExecuteChunk("Execute", k=5), drivers)
    statuses = [tick(leaf) for _ in range(5)]
    assert statuses == [S.RUNNING] * 4 + [S.SUCCESS]
    assert drivers.motion.commands == 5
    tick(leaf)
    leaf.stop(S.INVALID)  # halted while RUNNING (a timeout, an abort)
    assert drivers.arm.stopped


def test_execute_chunk_fails_on_an_unreachable_pose_without_moving():
    drivers = mock_drivers()
    select_target(drivers)
    chunk = np.zeros((10, 7))
    chunk[:, 2] = -0.02  # straight down, out of the workspace floor after a few steps
    drivers.motion.arm.q[2] = 0.06
    reader(bbk.CHUNK).set(bbk.CHUNK, chunk)
    leaf = setup(ExecuteChunk("Execute", k=10), drivers)
    while tick(leaf) == S.RUNNING:
        pass
    assert leaf.status == S.FAILURE
    assert reader(bbk.FAILURE_REASON).get(bbk.FAILURE_REASON).startswith("IK failure")
    assert drivers.motion.ee_pose()[2, 3] >= 0.05 and drivers.arm.stopped


def test_track_target_holds_then_aborts_after_T_max():
    drivers = mock_drivers(fruits=[{"id": 1, "centre": [0.70, 0.12, 0.50]}], leaves=[], dropouts={1: [1, 2, 3]})
    select_target(drivers)
    track = setup(TrackTarget("Track", T_max=2), drivers)
    detect, build = setup(Detect("Detect"), drivers), setup(BuildCandidates("Build"), drivers)
    results = []
    for _ in range(3):
        tick(detect), tick(build)
        results.append(tick(track))
    assert results == [S.SUCCESS, S.SUCCESS, S.FAILURE]
    assert reader(bbk.N_LOST).get(bbk.N_LOST) == 3


def test_retract_reaches_home_over_several_ticks():
    drivers = mock_drivers()
    drivers.motion.arm.q[:3] = [0.6, 0.1, 0.5]
    leaf = setup(Retract("Retract", distance=0.1), drivers)
    ticks = 0
    while tick(leaf) == S.RUNNING:
        ticks += 1
    assert leaf.status == S.SUCCESS and ticks > 2
    assert np.allclose(drivers.motion.ee_pose(), drivers.motion.named_pose("home"))


def test_record_attempt_fails_with_a_reason_before_any_attempt_and_records_one_after():
    from harvest_bt.behaviours.episode import RecordAttempt

    drivers = mock_drivers()
    leaf = setup(RecordAttempt("Record", outcome="failure"), drivers)
    assert tick(leaf) == S.FAILURE and leaf.feedback_message.startswith("no attempt started")
    select_target(drivers)
    leaf = setup(RecordAttempt("Record", outcome="failure"), drivers)
    assert tick(leaf) == S.SUCCESS
    [record] = reader(bbk.ATTEMPTS).get(bbk.ATTEMPTS)
    assert record["attempt"] == 1 and record["success"] is False and record["failure_reason"] == "budget exceeded"
