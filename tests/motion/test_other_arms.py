"""The motion stack on two outside arms, the UR5 (6 joints) and the Franka Panda (7), from their shipped
URDFs (harvest_bt/arms, example-robot-data): FK/IK round trips to random reachable poses from the home
posture, and the executor streaming chunks of actions and moves to a :class:`FakeArm` at the arm's
servo rate, every setpoint checked against the position, velocity, acceleration and jerk limits."""

from __future__ import annotations

import numpy as np
import pytest

from harvest_bt.drivers.fake_arm import ArmLimitError, FakeArm
from harvest_bt.drivers.mock.devices import ManualClock, ServoPolicy
from harvest_bt.method.transforms import matrix_to_rotvec
from harvest_bt.motion.config import ARMS_DIR, load_arm
from harvest_bt.motion.executor import CartesianExecutor
from standins import FakeGripper

ARMS = ["ur5", "panda"]


@pytest.fixture(scope="module", params=ARMS)
def arm(request):
    return load_arm(ARMS_DIR / request.param / "arm.yaml")


def _reached(kin, q, T) -> bool:
    T_sol = kin.fk(q)
    return (np.linalg.norm(T_sol[:3, 3] - T[:3, 3]) <= 1e-4
            and np.linalg.norm(matrix_to_rotvec(T_sol[:3, :3].T @ T[:3, :3])) <= 1e-3)


def test_the_descriptions_load_with_their_frames(arm):
    kin, config = arm.kinematics, arm.config
    assert kin.nq == len(config.arm_joints) == {"ur5": 6, "panda": 7}[config.path.parent.name]
    assert config.hand_eye is not None and np.allclose(kin.hand_eye, config.hand_eye.T)
    # eq. (6): the camera is FK times the hand-eye transform, at any configuration
    q = arm.home + 0.1
    np.testing.assert_allclose(kin.camera_pose(q), kin.fk(q) @ config.hand_eye.T, atol=1e-12)
    # at home the TCP points forward (+x of the base) and the image is upright (optical y down)
    T_BC = kin.camera_pose(arm.home)
    assert kin.fk(arm.home)[:3, 2] @ [1, 0, 0] > 0.999 and T_BC[:3, 1] @ [0, 0, -1] > 0.999


def test_ik_round_trips_random_reachable_poses_from_home(arm):
    """The issue's goal, ≥ 99 % of random reachable poses from the home posture; restarts measured."""
    kin = arm.kinematics
    rng = np.random.default_rng(7)
    goals = [kin.fk(rng.uniform(kin.lower, kin.upper)) for _ in range(200)]
    rates = {}
    for restarts in (0, 16):
        results = [kin.ik(T, arm.home, max_iter=200, restarts=restarts) for T in goals]
        assert all(r.success == _reached(kin, r.q, T) for r, T in zip(results, goals))
        assert all(np.all(r.q >= kin.lower) and np.all(r.q <= kin.upper) for r in results)
        rates[restarts] = np.mean([r.success for r in results])
    print(f"{arm.config.path.parent.name}: IK from home {rates[0]:.1%} plain, {rates[16]:.1%} with 16 restarts")
    assert rates[16] >= 0.99 and rates[16] >= rates[0]


def _executor(arm, **fake):
    clock = ManualClock()
    fake_arm = FakeArm(arm.kinematics.joint_names, arm.limits, arm.home, arm.config.servo_rate, clock=clock, **fake)
    motion = CartesianExecutor(arm.kinematics, fake_arm, FakeGripper(), arm.limits, named_poses={},
                               named_configurations={"home": arm.home},
                               workspace=(np.array([-1.0, -1.0, 0.0]), np.array([1.0, 1.0, 1.3])))
    return motion, fake_arm, clock


def test_an_act_chunk_streams_at_the_servo_rate_within_the_limits(arm):
    motion, fake_arm, clock = _executor(arm)
    home = motion.ee_pose()
    target = home[:3, 3] + [0.15, 0.06, -0.05]
    x_t = np.concatenate([home[:3, 3], matrix_to_rotvec(home[:3, :3]), [1.0]])
    e_t = np.concatenate([[1.0], np.zeros(2), target, [0.0, 0.0]])
    chunk = ServoPolicy(chunk_size=40, step=0.01).predict(np.zeros((4, 4, 3), np.uint8), x_t, e_t)
    chunk[:, 3:6] = [0.0, 0.0, 0.01]  # and a 0.4 rad turn about the base z over the chunk
    for action in chunk:
        assert not motion.execute_action(action).failed
    motion.stop()
    assert fake_arm.setpoints == pytest.approx(len(chunk) * arm.config.servo_rate / 12.0, rel=0.2)
    assert clock.now() == pytest.approx(fake_arm.setpoints / arm.config.servo_rate)
    assert max(fake_arm.peak.values()) <= 1.01 and not fake_arm.violations
    reached = motion.ee_pose()
    assert np.linalg.norm(reached[:3, 3] - target) < 0.005
    turned = matrix_to_rotvec(reached[:3, :3] @ home[:3, :3].T)
    assert turned[2] == pytest.approx(0.4, abs=0.02)


def test_a_jerky_chunk_is_smoothed_into_the_limits(arm):
    """Actions that reverse at the largest step every period: the stream stays inside every limit."""
    motion, fake_arm, _ = _executor(arm)
    zigzag = np.zeros((24, 7))
    zigzag[:, 0] = 0.02 * (-1) ** np.arange(24)
    zigzag[:, 5] = 0.15 * (-1) ** np.arange(24)
    for action in zigzag:
        assert not motion.execute_action(action).failed
    motion.stop()
    assert not fake_arm.violations and max(fake_arm.peak.values()) <= 1.01


def test_moves_reach_their_goals_within_the_limits(arm):
    motion, fake_arm, _ = _executor(arm)
    goal = motion.ee_pose()
    goal[:3, 3] += [0.12, -0.10, 0.08]
    status = motion.start_move(goal, path="line")
    while status.state == "running":
        status = motion.step()
    assert status.done and np.linalg.norm(motion.ee_pose()[:3, 3] - goal[:3, 3]) < 1e-3
    status = motion.start_move(motion.named_pose("home"), path="joint")
    while status.state == "running":
        status = motion.step()
    assert status.done and np.allclose(fake_arm.joint_positions(), arm.home, atol=1e-3)
    assert not fake_arm.violations and max(fake_arm.peak.values()) <= 1.01


def test_the_fake_arm_refuses_a_setpoint_past_a_limit(arm):
    fake_arm = FakeArm(arm.kinematics.joint_names, arm.limits, arm.home, arm.config.servo_rate)
    with pytest.raises(ArmLimitError, match=f"protective stop: setpoint 0: joint {arm.config.arm_joints[1]} velocity"):
        fake_arm.command_joint_positions(arm.home + np.eye(arm.kinematics.nq)[1] * 0.1)
    outside = arm.home.copy()
    outside[3] = arm.limits.upper[3] + 0.01
    counting = FakeArm(arm.kinematics.joint_names, arm.limits, outside, arm.config.servo_rate, strict=False)
    counting.command_joint_positions(outside)
    assert "position" in counting.violations[0] and counting.peak["position"] > 1
