"""Arm config loading, Pinocchio FK / Jacobian / IK of harvest_arm against hand-computed values, the gripper joints."""

from __future__ import annotations

import numpy as np
import pytest

from harvest_bt.method.transforms import matrix_to_rotvec, rotvec_to_matrix
from harvest_bt.motion.config import ArmLimits, load_arm_config
from harvest_bt.motion.kinematics import ArmKinematics, gripper_joints


def Rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def Ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


@pytest.fixture(scope="module")
def config():
    return load_arm_config()


@pytest.fixture(scope="module")
def kin(config):
    return ArmKinematics.from_urdf(config.urdf, config.arm_joints)


# -- config ------------------------------------------------------------------------------------------


def test_shipped_config_and_limits(config, kin):
    assert config.arm_joints == [f"joint{i}" for i in range(1, 7)]
    assert config.urdf.name == "harvest_arm.urdf" and config.urdf.is_file()
    assert config.gripper_joint == "finger_left_joint" and config.gripper_max_opening == pytest.approx(0.045)
    limits = ArmLimits.from_config(config, kin)
    np.testing.assert_allclose(limits.lower, [-2.967, -2.094, -2.618, -2.967, -2.094, -2.967])
    np.testing.assert_allclose(limits.upper, -limits.lower)
    np.testing.assert_allclose(limits.max_velocity, [2.0, 2.0, 2.5, 3.0, 3.0, 3.0])
    np.testing.assert_allclose(limits.max_acceleration, [6.0, 6.0, 8.0, 10.0, 10.0, 10.0])
    np.testing.assert_allclose(limits.max_jerk, [60.0, 60.0, 80.0, 100.0, 100.0, 100.0])


@pytest.mark.parametrize("key, value", [
    ("max_jerk", "[60, 60, 80]"),             # wrong length
    ("max_acceleration", "[6, 6, 8, 10, 10, -1]"),
    ("gripper_max_opening", "0"),
    ("arm_joints", "[joint1, joint1]"),
    ("urdf", "missing.urdf"),
])
def test_invalid_config_names_file_and_key(tmp_path, config, key, value):
    text = config.path.read_text()
    lines = [f"{key}: {value}" if line.startswith(f"{key}:") else line for line in text.splitlines()]
    (tmp_path / "harvest_arm.urdf").write_text(config.urdf.read_text())
    bad = tmp_path / "arm.yaml"
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError) as info:
        load_arm_config(bad)
    assert str(bad) in str(info.value) and repr(key) in str(info.value)


def test_missing_key_is_named(tmp_path, config):
    (tmp_path / "harvest_arm.urdf").write_text(config.urdf.read_text())
    bad = tmp_path / "arm.yaml"
    bad.write_text("\n".join(l for l in config.path.read_text().splitlines() if not l.startswith("max_jerk")))
    with pytest.raises(ValueError, match="'max_jerk'"):
        load_arm_config(bad)


def test_unknown_or_misordered_joints_rejected(config):
    with pytest.raises(ValueError, match="joint9"):
        ArmKinematics.from_urdf(config.urdf, ["joint1", "joint9"])
    with pytest.raises(ValueError, match="URDF order"):
        ArmKinematics.from_urdf(config.urdf, ["joint2", "joint1", "joint3", "joint4", "joint5", "joint6"])


# -- forward kinematics ------------------------------------------------------------------------------


def test_reduced_model_has_the_arm_joints(kin):
    assert kin.joint_names == [f"joint{i}" for i in range(1, 7)] and kin.nq == 6


def test_neutral_pose_by_hand(kin):
    # Joint origins along z: 0.10 + 0.10 + 0.40 + 0.25 + 0.10 + 0.06, tcp 0.10 above link6.
    T = kin.fk(np.zeros(6))
    np.testing.assert_allclose(T[:3, 3], [0.0, 0.0, 1.36], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-12)
    # camera_optical: (-0.05, 0, -0.10) from the tcp, yaw -90°.
    C = kin.camera_pose(np.zeros(6))
    np.testing.assert_allclose(C[:3, 3], [-0.05, 0.0, 1.26], atol=1e-12)
    np.testing.assert_allclose(C[:3, :3], Rz(-np.pi / 2), atol=1e-7)
    np.testing.assert_allclose(kin.hand_eye[:3, 3], [-0.05, 0.0, -0.10], atol=1e-12)
    np.testing.assert_allclose(kin.hand_eye[:3, :3], Rz(-np.pi / 2), atol=1e-7)


def test_bent_poses_by_hand(kin):
    # joint2 = 90° lays the arm at shoulder height (z = 0.45) along +x: 0.40 + 0.25 + 0.10 + 0.06 + 0.10 = 0.91.
    T = kin.fk([0.0, np.pi / 2, 0, 0, 0, 0])
    np.testing.assert_allclose(T[:3, 3], [0.91, 0.0, 0.45], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], Ry(np.pi / 2), atol=1e-12)
    # joint1 = 90° then swings it to +y; joint3 = -90° bends the forearm (0.51 m past the elbow) back up.
    T = kin.fk([np.pi / 2, np.pi / 2, -np.pi / 2, 0, 0, 0])
    np.testing.assert_allclose(T[:3, 3], [0.0, 0.40, 0.45 + 0.51], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], Rz(np.pi / 2), atol=1e-12)
    # Camera always = tcp · hand-eye (eq. 6).
    q = np.array([0.3, -0.4, 1.1, 0.2, 0.7, -0.5])
    np.testing.assert_allclose(kin.camera_pose(q), kin.fk(q) @ kin.hand_eye, atol=1e-12)


def test_jacobian_is_base_aligned_twist(kin):
    q = np.array([0.3, -0.4, 1.1, 0.2, 0.7, -0.5])
    dq = 1e-6 * np.array([1.0, -2.0, 0.5, 3.0, -1.0, 2.0])
    J = kin.jacobian(q)
    T0, T1 = kin.fk(q), kin.fk(q + dq)
    np.testing.assert_allclose(T1[:3, 3] - T0[:3, 3], J[:3] @ dq, atol=1e-11)
    np.testing.assert_allclose(matrix_to_rotvec(T1[:3, :3] @ T0[:3, :3].T), J[3:] @ dq, atol=1e-11)


def test_joint_motion_inverts_the_differential_kinematics(kin):
    """qd, qdd from a TCP twist and its derivative: integrating them reproduces the TCP motion."""
    q = np.array([0.3, -0.4, 1.1, 0.2, 0.7, -0.5])
    twist = np.array([0.05, -0.02, 0.01, 0.1, 0.0, -0.2])
    twist_dot = np.array([0.3, 0.1, -0.2, 0.5, -0.4, 0.2])
    qd, qdd = kin.joint_motion(q, twist, twist_dot)
    np.testing.assert_allclose(kin.jacobian(q) @ qd, twist, atol=1e-4)
    h = 1e-4  # second-order Taylor step in joint space vs. the TCP's own second-order motion
    T0, T1 = kin.fk(q), kin.fk(q + qd * h + 0.5 * qdd * h * h)
    expected = T0[:3, 3] + twist[:3] * h + 0.5 * twist_dot[:3] * h * h
    np.testing.assert_allclose(T1[:3, 3], expected, atol=1e-10)


# -- inverse kinematics ------------------------------------------------------------------------------


def random_q(kin, rng, n):
    """Random configurations within the limits, away from them by 0.2 rad (so a perturbed seed is fair)."""
    return rng.uniform(kin.lower + 0.2, kin.upper - 0.2, size=(n, kin.nq))


def test_ik_round_trips_random_reachable_poses(kin):
    rng = np.random.default_rng(1)
    for q in random_q(kin, rng, 200):
        T = kin.fk(q)
        result = kin.ik(T, q + rng.normal(0.0, 0.05, kin.nq))
        assert result.success, result
        assert result.pos_error <= 1e-4 and result.rot_error <= 1e-3
        T_sol = kin.fk(result.q)
        assert np.linalg.norm(T_sol[:3, 3] - T[:3, 3]) <= 1e-4
        assert np.linalg.norm(matrix_to_rotvec(T_sol[:3, :3].T @ T[:3, :3])) <= 1e-3


def test_warm_started_small_steps_take_few_iterations(kin):
    rng = np.random.default_rng(2)
    iterations = []
    for q in random_q(kin, rng, 100):
        T = kin.fk(q)
        T[:3, 3] += rng.normal(size=3) * 0.015 / np.sqrt(3)
        T[:3, :3] = rotvec_to_matrix(rng.normal(size=3) * 0.02) @ T[:3, :3]
        result = kin.ik(T, q)
        if np.min(np.abs(np.linalg.svd(kin.jacobian(q), compute_uv=False))) > 0.05:  # not near a singularity
            assert result.success and result.iterations <= 5, result
            iterations.append(result.iterations)
    assert len(iterations) > 50 and np.mean(iterations) <= 3.5


def test_ik_reports_unreachable_pose_without_raising(kin):
    q0 = np.array([0.0, -0.112, 1.385, 0.0, 0.297, -1.571])
    T = kin.fk(q0)
    T[:3, 3] = [3.0, 0.0, 1.0]
    result = kin.ik(T, q0)
    assert not result.success
    assert result.pos_error > 1.5 and result.iterations == 50
    assert np.all(result.q >= kin.lower) and np.all(result.q <= kin.upper)


def test_ik_never_leaves_joint_limits(kin):
    rng = np.random.default_rng(3)
    # Goals that need a joint past its limit (FK of out-of-range q), and goals from far-off seeds.
    for q in random_q(kin, rng, 50):
        beyond = q.copy()
        j = rng.integers(kin.nq)
        beyond[j] = kin.upper[j] + 0.3 if rng.random() < 0.5 else kin.lower[j] - 0.3
        for goal, seed in ((kin.fk(beyond), q), (kin.fk(q), rng.uniform(kin.lower, kin.upper))):
            result = kin.ik(goal, seed)
            assert np.all(result.q >= kin.lower) and np.all(result.q <= kin.upper)
            assert result.success == (result.pos_error <= 1e-4 and result.rot_error <= 1e-3)


def test_the_shipped_arm_lives_in_the_core_and_names_its_urdf(config):
    assert config.path.parent.name == "harvest_arm" and config.path.parent.parent.name == "arms"
    assert config.urdf.parent == config.path.parent


def test_gripper_joints_come_from_the_urdf(config):
    # harvest_arm.urdf: finger_left_joint velocity 0.1 m/s; finger_right_joint mimics it 1:1, offset 0
    gripper = gripper_joints(config.urdf, config.gripper_joint)
    assert gripper.joint == "finger_left_joint" and gripper.velocity_limit == pytest.approx(0.1)
    assert dict(gripper.mimics) == {"finger_right_joint": (1.0, 0.0)}
    with pytest.raises(ValueError, match="no joint 'thumb'"):
        gripper_joints(config.urdf, "thumb")
