"""The closed-form kinematics of harvest_arm against Pinocchio's FK and IK, and its structure checks."""

from __future__ import annotations

import numpy as np
import pytest

from harvest_bt.motion.closed_form import ArmGeometry, arm_fk, arm_geometry, arm_ik, arm_ik_all
from harvest_bt.motion.config import load_arm_config
from harvest_bt.motion.kinematics import ArmKinematics


@pytest.fixture(scope="module")
def kin() -> ArmKinematics:
    config = load_arm_config()
    return ArmKinematics.from_urdf(config.urdf, config.arm_joints)


def test_the_geometry_is_the_urdfs(kin):
    g = arm_geometry()
    # harvest_arm.urdf: joint1 z 0.35, joint2 0.10, joint3 0.40, joint4 0.25, joint5 0.10, joint6 0.06, tcp 0.10
    assert (g.shoulder, g.upper_arm, g.forearm, g.wrist_to_tcp) == pytest.approx((0.45, 0.40, 0.35, 0.16), abs=1e-15)
    assert np.array_equal(g.lower, kin.lower) and np.array_equal(g.upper, kin.upper)
    assert np.array_equal(g.T_EC, kin.hand_eye)
    assert g.joint_names == tuple(kin.joint_names) == tuple(f"joint{i}" for i in range(1, 7))


def test_fk_equals_pinocchio_on_random_configurations(kin):
    rng = np.random.default_rng(0)
    for q in rng.uniform(kin.lower, kin.upper, size=(500, 6)):
        assert np.abs(arm_fk(q) - kin.fk(q)).max() < 1e-12


def test_every_ik_solution_reproduces_the_pose(kin):
    g = arm_geometry()
    rng = np.random.default_rng(1)
    solved = front = 0
    for q in rng.uniform(kin.lower * 0.9, kin.upper * 0.9, size=(500, 6)):
        T = kin.fk(q)
        solutions = arm_ik_all(T[:3, 3], T[:3, :3])
        for s in solutions:
            assert np.all(s >= kin.lower) and np.all(s <= kin.upper)
            assert np.abs(kin.fk(s) - T).max() < 1e-9
        solved += len(solutions)
        # Reached with the wrist in front of joint1 (the closed form does not reach over the back),
        # the configuration it came from is among the solutions.
        wrist = T[:3, 3] - g.wrist_to_tcp * T[:3, 2]
        if np.cos(q[0]) * wrist[0] + np.sin(q[0]) * wrist[1] > 1e-6:
            front += 1
            assert np.abs(arm_ik(T[:3, 3], T[:3, :3], q_ref=q) - q).max() < 1e-6
    assert front > 200 and solved > 1000  # several branches (elbow up/down, wrist flip) per pose


def test_the_closed_form_agrees_with_pinocchios_numerical_ik(kin):
    rng = np.random.default_rng(2)
    q0 = np.array([0.0, 0.3, 1.2, 0.0, -1.0, 0.0])
    for dq in rng.uniform(-0.3, 0.3, size=(50, 6)):
        T = kin.fk(q0 + dq)
        numeric = kin.ik(T, q0, max_iter=100)
        assert numeric.success
        closed = arm_ik(T[:3, 3], T[:3, :3], q_ref=numeric.q)
        assert np.abs(closed - numeric.q).max() < 1e-3
        assert np.abs(arm_fk(closed) - T).max() < 1e-9


def test_unreachable_poses_and_limits():
    R = np.eye(3)
    assert arm_ik(np.array([2.0, 0.0, 0.5]), R) is None      # beyond the stretched arm
    assert arm_ik_all(np.array([2.0, 0.0, 0.5]), R) == []
    T = arm_fk(np.array([0.0, 0.3, 1.2, 0.0, -1.0, 0.0]))
    assert arm_ik(T[:3, 3], T[:3, :3], margin=10.0) is None  # every solution outside the shrunk limits


def _edited_urdf(tmp_path, old: str, new: str):
    text = load_arm_config().urdf.read_text()
    assert old in text
    path = tmp_path / "arm.urdf"
    path.write_text(text.replace(old, new, 1))
    return ArmKinematics.from_urdf(path, [f"joint{i}" for i in range(1, 7)])


def test_an_arm_of_another_structure_is_refused(tmp_path):
    joint4_axis = '<origin xyz="0 0 0.25" rpy="0 0 0"/>\n    <axis xyz="0 0 1"/>'
    with pytest.raises(ValueError, match="joint types"):
        ArmGeometry.from_kinematics(_edited_urdf(tmp_path, joint4_axis, joint4_axis.replace('"0 0 1"', '"1 0 0"')))
    with pytest.raises(ValueError, match="joint3 origin is not a pure z offset"):
        ArmGeometry.from_kinematics(_edited_urdf(tmp_path, '<origin xyz="0 0 0.40" rpy="0 0 0"/>',
                                                 '<origin xyz="0.02 0 0.40" rpy="0 0 0"/>'))
    tcp = '<child link="tcp"/>\n    <origin xyz="0 0 0.10" rpy="0 0 0"/>'
    with pytest.raises(ValueError, match="frame 'tcp' is not a pure z offset"):
        ArmGeometry.from_kinematics(_edited_urdf(tmp_path, tcp, tcp.replace('rpy="0 0 0"', 'rpy="0 0.1 0"')))
