"""CartesianExecutor over a perfect-tracking fake arm: actions, workspace, IK failures, moves, stop."""

from __future__ import annotations

import numpy as np
import pytest

from harvest_bt.interfaces import Motion
from harvest_bt.method.transforms import matrix_to_rotvec, rotvec_to_matrix
from harvest_bt.motion.config import ArmLimits, load_arm_config
from harvest_bt.motion.executor import CartesianExecutor
from harvest_bt.motion.kinematics import ArmKinematics
from standins import FakeGripper

# A generic configuration well away from singularities (joint5 far from 0: the wrist is not aligned).
HOME_Q = np.array([0.3, 0.2, 1.6, 0.4, -0.9, -1.2])
WORKSPACE = (np.array([-0.3, -0.7, 0.05]), np.array([1.0, 0.7, 1.2]))
SERVO_DT = 1.0 / 120.0


class FakeArm:
    """Perfect joint tracker at 120 Hz: measured q = last command; every command is recorded."""

    servo_rate = 120.0

    def __init__(self, joint_names: list[str], q0: np.ndarray) -> None:
        self.joint_names = list(joint_names)
        self.q = np.array(q0, dtype=float)
        self.commands: list[np.ndarray] = []
        self.stops = 0

    def joint_positions(self) -> np.ndarray:
        return self.q.copy()

    def joint_velocities(self) -> np.ndarray:
        return np.zeros_like(self.q)

    def command_joint_positions(self, q: np.ndarray) -> None:
        self.q = np.array(q, dtype=float)
        self.commands.append(self.q)

    def stop(self) -> None:
        self.stops += 1


@pytest.fixture(scope="module")
def model():
    config = load_arm_config()
    kin = ArmKinematics.from_urdf(config.urdf, config.arm_joints)
    return kin, ArmLimits.from_config(config, kin)


@pytest.fixture
def rig(model):
    """(executor, arm, gripper) starting at HOME_Q."""
    kin, limits = model

    def make(q0=HOME_Q, workspace=WORKSPACE, **kwargs):
        arm, gripper = FakeArm(kin.joint_names, q0), FakeGripper()
        named = {"home": kin.fk(HOME_Q), "bin": kin.fk(np.array([1.2, -0.3, 1.8, 0.0, -0.9, -1.571]))}
        executor = CartesianExecutor(kin, arm, gripper, limits, named_poses=named, workspace=workspace, **kwargs)
        return executor, arm, gripper

    return make


def test_reachable_answers_by_ik_without_moving(rig):
    executor, arm, _ = rig()
    home = executor.ee_pose()
    assert executor.reachable(home)
    near = home.copy()
    near[:3, 3] += [0.05, 0.02, -0.03]
    assert executor.reachable(near)
    far = home.copy()
    far[:3, 3] = [1.6, 0.2, 0.4]  # beyond the arm's ~0.9 m
    assert not executor.reachable(far)
    boxed, _, _ = rig(workspace=(home[:3, 3] - 0.01, home[:3, 3] + 0.01))  # IK reaches it, the box does not
    assert boxed.reachable(home) and not boxed.reachable(near)
    assert arm.commands == [] and np.allclose(arm.joint_positions(), HOME_Q)


def setpoints(arm: FakeArm, start: np.ndarray | None = None) -> np.ndarray:
    q = np.array(arm.commands)
    return q if start is None else np.vstack([start, q])


def assert_within_limits(q: np.ndarray, limits: ArmLimits) -> None:
    v = np.diff(q, axis=0) / SERVO_DT
    a = np.diff(v, axis=0) / SERVO_DT
    j = np.diff(a, axis=0) / SERVO_DT
    assert np.all(np.abs(v) <= limits.max_velocity * (1 + 1e-6)), np.abs(v).max(axis=0)
    assert np.all(np.abs(a) <= limits.max_acceleration * (1 + 1e-6) + 1e-6), np.abs(a).max(axis=0)
    assert np.all(np.abs(j) <= limits.max_jerk * (1 + 1e-6) + 1e-3), np.abs(j).max(axis=0)
    assert np.all(q >= limits.lower) and np.all(q <= limits.upper)


def run_move(executor: CartesianExecutor, goal: np.ndarray, max_steps: int = 200):
    status = executor.start_move(goal)
    states = [status.state]
    while status.state == "running" and len(states) < max_steps:
        status = executor.step()
        states.append(status.state)
    return status, states


def test_is_a_motion_driver(rig):
    executor, _, _ = rig()
    assert isinstance(executor, Motion) and executor.control_rate == 12.0
    assert executor.servo_steps == 10
    np.testing.assert_allclose(executor.ee_pose(), executor.kinematics.fk(HOME_Q))
    np.testing.assert_allclose(executor.camera_pose(), executor.ee_pose() @ executor.kinematics.hand_eye, atol=1e-12)


def smooth_chunk(n: int = 40) -> np.ndarray:
    """A policy-like chunk: 5–10 mm steps along one direction, a slowly varying turn, gripper closing."""
    i = np.arange(n)
    direction = np.array([0.5, 0.6, -0.3]) / np.linalg.norm([0.5, 0.6, -0.3])
    chunk = np.zeros((n, 7))
    chunk[:, :3] = direction * (0.0075 + 0.0025 * np.sin(2 * np.pi * i / 20))[:, None]
    chunk[:, 3:6] = np.array([0.004, -0.003, 0.006]) * (1 + 0.5 * np.cos(2 * np.pi * i / 15))[:, None]
    chunk[:, 6] = np.linspace(1.0, 0.0, n)
    return chunk


def test_chunk_moves_tcp_by_summed_displacement(rig, model):
    executor, arm, gripper = rig()
    periods = []
    executor.step_observers.append(lambda: periods.append(len(arm.commands)))
    T0 = executor.ee_pose()
    chunk = smooth_chunk()
    for a in chunk:
        assert executor.execute_action(a).done
    # the commanded target accumulates the actions exactly (docs/design.md §3: p' = p + Δp, R' = Exp(Δr)·R) ...
    R_expected = T0[:3, :3]
    for a in chunk:
        R_expected = rotvec_to_matrix(a[3:6]) @ R_expected
    np.testing.assert_allclose(executor.target_pose[:3, 3], T0[:3, 3] + chunk[:, :3].sum(axis=0), atol=1e-12)
    np.testing.assert_allclose(executor.target_pose[:3, :3], R_expected, atol=1e-12)
    # ... and the arm tracks it: ~0.1 mm behind at the end of a smooth stream, on it once settled
    T = executor.ee_pose()
    assert np.linalg.norm(T[:3, 3] - executor.target_pose[:3, 3]) < 1e-3
    for _ in range(3):
        assert executor.execute_action(np.zeros(7)).done
    T = executor.ee_pose()
    np.testing.assert_allclose(T[:3, 3], T0[:3, 3] + chunk[:, :3].sum(axis=0), atol=2e-4)
    assert np.linalg.norm(matrix_to_rotvec(T[:3, :3].T @ R_expected)) < 2e-3
    # one control period = 10 servo setpoints per action, observers after each; the gripper follows g
    assert periods == [10 * (i + 1) for i in range(43)]
    assert gripper.calls == pytest.approx(list(chunk[:, 6]) + [0.0] * 3)
    assert_within_limits(setpoints(arm, HOME_Q), model[1])


def test_noisy_stream_stays_within_limits(rig, model):
    executor, arm, _ = rig()
    rng = np.random.default_rng(0)
    chunk = np.zeros((50, 7))
    chunk[:, :3] = rng.normal(0.0, 0.008, size=(50, 3))
    chunk[:, 3:6] = rng.normal(0.0, 0.02, size=(50, 3))
    for a in chunk:
        assert executor.execute_action(a).done
    executor.stop()
    assert_within_limits(setpoints(arm, HOME_Q), model[1])


def test_actions_are_clamped_per_step(rig):
    executor, _, _ = rig()
    p0 = executor.ee_pose()[:3, 3]
    assert executor.execute_action(np.array([0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 1.0])).done
    np.testing.assert_allclose(executor.target_pose[:3, 3] - p0, [0.0, 0.02, 0.0], atol=1e-12)
    R0 = executor.target_pose[:3, :3]
    assert executor.execute_action(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0])).done
    assert np.linalg.norm(matrix_to_rotvec(executor.target_pose[:3, :3] @ R0.T)) == pytest.approx(0.15)


@pytest.mark.parametrize("bad", [np.array([0.01, np.nan, 0, 0, 0, 0, 1]), np.array([0.01, 0, 0, np.inf, 0, 0, 1]),
                                 np.zeros(6), np.zeros((2, 7))])
def test_bad_action_rejected_without_motion(rig, bad):
    executor, arm, gripper = rig()
    status = executor.execute_action(bad)
    assert status.failed and "not 7 finite numbers" in status.reason
    assert arm.commands == [] and gripper.calls == []


def test_workspace_clamp(rig, model):
    kin, _ = model
    p0 = kin.fk(HOME_Q)[:3, 3]
    top = p0[2] + 0.03
    executor, arm, _ = rig(workspace=(WORKSPACE[0], np.array([1.0, 0.7, top])))
    for _ in range(10):
        assert executor.execute_action(np.array([0.0, 0.0, 0.01, 0, 0, 0, 1.0])).done
        assert executor.target_pose[2, 3] <= top + 1e-12
    for _ in range(6):  # let the arm settle at the face
        assert executor.execute_action(np.zeros(7)).done
    p = executor.ee_pose()[:3, 3]
    assert p[2] == pytest.approx(top, abs=2e-4)
    np.testing.assert_allclose(p[:2], p0[:2], atol=1e-3)
    # a move goal outside the box fails up front, with no motion
    n = len(arm.commands)
    goal = executor.ee_pose()
    goal[2, 3] = top + 0.05
    status = executor.start_move(goal)
    assert status.failed and status.reason.startswith("IK failure:") and "outside the workspace" in status.reason
    assert len(arm.commands) == n


def test_beyond_reach_fails_with_ik_failure_and_no_motion(rig, model):
    big = (np.full(3, -5.0), np.full(3, 5.0))
    executor, arm, _ = rig(workspace=big)
    # an action stream outwards along +x: the arm reaches its limit of reach, then IK fails
    for _ in range(60):
        n = len(arm.commands)
        target_before = executor.target_pose
        status = executor.execute_action(np.array([0.02, 0.0, 0.0, 0, 0, 0, 1.0]))
        if status.failed:
            break
    assert status.failed and status.reason.startswith("IK failure:"), status
    assert len(arm.commands) == n  # the failing action commanded nothing
    np.testing.assert_array_equal(executor.target_pose, target_before)
    assert_within_limits(setpoints(arm, HOME_Q), model[1])
    # a move to a pose 3 m away fails up front
    executor.stop()
    n = len(arm.commands)
    goal = executor.ee_pose()
    goal[:3, 3] = [3.0, 0.0, 0.7]
    status = executor.start_move(goal)
    assert status.failed and status.reason.startswith("IK failure:")
    assert len(arm.commands) == n


def test_joint_limit_stops_stream_within_limits(rig, model):
    _, limits = model
    q0 = HOME_Q.copy()
    q0[5] = limits.upper[5] - 0.4  # joint6 (roll about the approach axis) near its limit
    executor, arm, _ = rig(q0=q0)
    axis = executor.ee_pose()[:3, 2]
    statuses = [executor.execute_action(np.concatenate([np.zeros(3), 0.1 * axis, [1.0]])) for _ in range(8)]
    assert statuses[0].done and statuses[-1].failed and statuses[-1].reason.startswith("IK failure:")
    executor.stop()
    assert_within_limits(setpoints(arm, q0), limits)
    assert np.max(setpoints(arm)[:, 5]) <= limits.upper[5]


def test_line_into_a_joint_limit_fails_before_moving(rig, model):
    """A goal reachable on another wrist branch, but not along the straight line from here."""
    kin, limits = model
    q0 = HOME_Q.copy()
    q0[5] = limits.upper[5] - 0.4
    executor, arm, _ = rig(q0=q0)
    T0 = executor.ee_pose()
    goal = T0.copy()
    goal[:3, :3] = T0[:3, :3] @ rotvec_to_matrix([0.0, 0.0, 1.0])  # +1 rad about the approach axis
    assert kin.ik(goal, q0 - np.array([0, 0, 0, 0, 0, 2 * np.pi - 1.0])).success  # joint6 the other way round
    status = executor.start_move(goal)
    assert status.failed and status.reason.startswith("IK failure: the straight line"), status
    assert arm.commands == [] and executor.step().done


def test_retract_is_a_straight_line(rig, model):
    kin, limits = model
    executor, arm, _ = rig()
    T0 = executor.ee_pose()
    goal = T0.copy()
    goal[:3, 3] -= 0.20 * T0[:3, 2]  # 20 cm back along the approach axis
    status, states = run_move(executor, goal)
    assert status.done and states[0] == "running" and set(states[:-1]) == {"running"}
    # ~0.8 s at 0.25 m/s plus the ramps; the last step waited for the arm to settle
    assert 9 <= len(states) - 1 <= 14
    P = np.array([kin.fk(q)[:3, 3] for q in arm.commands])
    a, b = T0[:3, 3], goal[:3, 3]
    u = (b - a) / np.linalg.norm(b - a)
    along = (P - a) @ u
    deviation = np.linalg.norm(P - a - np.outer(along, u), axis=1)
    assert deviation.max() < 5e-3, deviation.max()
    assert along.min() > -1e-3 and along.max() < 0.20 + 1e-3  # no overshoot past either end
    for q in arm.commands:
        assert np.linalg.norm(matrix_to_rotvec(kin.fk(q)[:3, :3].T @ T0[:3, :3])) < 0.01
    np.testing.assert_allclose(executor.ee_pose()[:3, 3], b, atol=1e-4)
    np.testing.assert_allclose(arm.commands[-1], arm.commands[-2], atol=1e-12)  # at rest
    assert_within_limits(setpoints(arm, HOME_Q), limits)
    assert executor.step().done  # no move pending


def test_line_near_a_singularity_is_slowed_to_stay_on_it(rig, model):
    """From a nearly aligned wrist (joint5 = 0.19 rad) the line to a drop pose needs joint speeds beyond
    the limits at the nominal speed: the move is slowed down, and stays within limits and on the line."""
    kin, limits = model
    q0 = np.array([0.0, -0.944, 2.327, 0.0, 0.187, 0.0])
    executor, arm, _ = rig(q0=q0)
    T0, goal = kin.fk(q0), kin.fk(np.array([-1.57, 0.27, 1.08, 0.0, 1.79, 1.57]))
    status, states = run_move(executor, goal, max_steps=400)
    assert status.done
    nominal = np.linalg.norm(goal[:3, 3] - T0[:3, 3]) / 0.25 * 12
    assert len(states) - 1 > 1.5 * nominal
    assert_within_limits(setpoints(arm, q0), limits)
    P = np.array([kin.fk(q)[:3, 3] for q in arm.commands])
    a, b = T0[:3, 3], goal[:3, 3]
    u = (b - a) / np.linalg.norm(b - a)
    assert np.linalg.norm(P - a - np.outer((P - a) @ u, u), axis=1).max() < 5e-3
    np.testing.assert_allclose(executor.ee_pose()[:3, 3], b, atol=1e-4)


def test_move_rotates_by_slerp(rig, model):
    kin, limits = model
    executor, arm, _ = rig()
    T0 = executor.ee_pose()
    goal = T0.copy()
    goal[:3, :3] = rotvec_to_matrix([0.0, 0.0, 0.6]) @ T0[:3, :3]
    status, states = run_move(executor, goal)
    assert status.done
    assert len(states) - 1 >= np.ceil(0.6 * 12)  # at most 1 rad/s
    for q in arm.commands:
        assert np.linalg.norm(kin.fk(q)[:3, 3] - T0[:3, 3]) < 3e-3
    np.testing.assert_allclose(executor.ee_pose(), goal, atol=1e-3)
    assert_within_limits(setpoints(arm, HOME_Q), limits)


def test_named_poses_and_move_there(rig):
    executor, arm, _ = rig()
    with pytest.raises(KeyError, match="home, bin"):
        executor.named_pose("nowhere")
    bin_pose = executor.named_pose("bin")
    status, _ = run_move(executor, bin_pose)
    assert status.done
    np.testing.assert_allclose(executor.ee_pose(), bin_pose, atol=1e-3)
    status, _ = run_move(executor, executor.named_pose("home"))
    assert status.done
    np.testing.assert_allclose(executor.ee_pose(), executor.named_pose("home"), atol=1e-3)


def test_stop_brakes_to_rest_within_limits(rig, model):
    _, limits = model
    executor, arm, _ = rig()
    periods = []
    executor.step_observers.append(lambda: periods.append(len(arm.commands)))
    for _ in range(12):
        executor.execute_action(np.array([0.0, 0.008, 0.0, 0, 0, 0, 1.0]))
    assert np.abs(arm.commands[-1] - arm.commands[-2]).max() > 1e-4  # still moving
    executor.stop()
    q = setpoints(arm, HOME_Q)
    assert_within_limits(q, limits)
    np.testing.assert_allclose(q[-1], q[-2], atol=1e-12)
    assert arm.stops == 1 and len(arm.commands) % 10 == 0 and periods[-1] == len(arm.commands)
    # braking overshoots the last target by at most a few mm, and the next action starts from rest there
    assert np.linalg.norm(executor.ee_pose()[:3, 3] - executor.target_pose[:3, 3]) < 1e-9
    n = len(arm.commands)
    executor.stop()
    assert arm.stops == 2 and len(arm.commands) == n  # repeated stop: nothing to brake


def test_hold_keeps_the_arm_at_its_target(rig, model):
    _, limits = model
    executor, arm, _ = rig()
    periods = []
    executor.step_observers.append(lambda: periods.append(len(arm.commands)))
    assert executor.hold().done  # at rest: one period of the same setpoint
    assert len(arm.commands) == 10 and np.all(np.array(arm.commands) == HOME_Q)
    for _ in range(8):
        executor.execute_action(np.array([0.0, 0.008, 0.0, 0, 0, 0, 1.0]))
    target = executor.target_pose
    for _ in range(4):  # moving: settles onto the last target
        assert executor.hold().done
    assert periods == [10 * (i + 1) for i in range(13)]
    np.testing.assert_allclose(executor.ee_pose()[:3, 3], target[:3, 3], atol=1e-4)  # within the IK tolerance
    np.testing.assert_allclose(arm.commands[-1], arm.commands[-10], atol=1e-12)
    assert_within_limits(setpoints(arm, HOME_Q), limits)


def test_stop_when_idle_and_step_without_move(rig):
    executor, arm, _ = rig()
    executor.stop()
    executor.stop()
    assert arm.stops == 2 and arm.commands == []
    assert executor.step().done


def test_halted_move_then_stream_resumes_smoothly(rig, model):
    _, limits = model
    executor, arm, _ = rig()
    T0 = executor.ee_pose()
    goal = T0.copy()
    goal[:3, 3] -= 0.2 * T0[:3, 2]
    assert executor.start_move(goal).state == "running"
    for _ in range(4):
        assert executor.step().state == "running"
    executor.stop()  # halted mid-move
    assert executor.step().done  # the move is gone
    for _ in range(5):
        assert executor.execute_action(np.array([0.005, 0.0, 0.0, 0, 0, 0, 1.0])).done
    assert_within_limits(setpoints(arm, HOME_Q), limits)


def test_resyncs_after_the_arm_was_moved_elsewhere(rig, model):
    kin, limits = model
    executor, arm, _ = rig()
    executor.execute_action(np.array([0.005, 0.0, 0.0, 0, 0, 0, 1.0]))
    executor.stop()
    teleported = HOME_Q + np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.0])
    arm.q = teleported.copy()  # e.g. a sim reset
    n = len(arm.commands)
    assert executor.execute_action(np.array([0.0, 0.0, 0.005, 0, 0, 0, 1.0])).done
    assert_within_limits(np.vstack([teleported, arm.commands[n:]]), limits)  # started from where the arm is
    expected = kin.fk(teleported)[:3, 3] + [0.0, 0.0, 0.005]
    np.testing.assert_allclose(executor.target_pose[:3, 3], expected, atol=1e-12)


@pytest.mark.parametrize("fault", ["never reached", "ruckig error"])
def test_a_move_that_never_settles_fails_and_stops_the_arm(rig, model, monkeypatch, fault):
    """A smoother that never reports its target reached (or reports a Ruckig error) must not hang the
    tick: the move fails with the reason within MAX_SETTLE_S of run clock, the arm is stopped."""
    from harvest_bt.motion.smoothing import JointSmoother

    executor, arm, _ = rig()
    T0 = executor.ee_pose()
    goal = T0.copy()
    goal[:3, 3] -= 0.05 * T0[:3, 2]
    monkeypatch.setattr(JointSmoother, "reached", property(lambda self: False))
    if fault == "ruckig error":
        monkeypatch.setattr(JointSmoother, "failed", property(lambda self: "ErrorSynchronizationCalculation"))
    n_before = len(arm.commands)
    status, states = run_move(executor, goal)
    assert status.failed and "arm stopped" in status.reason
    assert ("did not settle" if fault == "never reached" else "ErrorSynchronizationCalculation") in status.reason
    periods = (len(arm.commands) - n_before) / executor.servo_steps
    assert periods <= executor.MAX_SETTLE_S * executor.control_rate + 20
    assert arm.stops >= 1
