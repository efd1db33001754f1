"""IK of a redundant (7-joint) arm: the Franka Panda's kinematic chain (joint origins and limits as
in franka_description), written here as a URDF with a TCP and a camera frame on the hand, so that
nothing is downloaded. Round trips from a neutral start, the null space pulling towards mid-range,
restarts that are reproducible."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harvest_bt.method.transforms import matrix_to_rotvec
from harvest_bt.motion.kinematics import ArmKinematics

HALF_PI = math.pi / 2
#: (xyz, rpy, lower, upper) of the Panda's seven revolute joints, each about its local z
PANDA = [
    ((0, 0, 0.333), (0, 0, 0), -2.8973, 2.8973),
    ((0, 0, 0), (-HALF_PI, 0, 0), -1.7628, 1.7628),
    ((0, -0.316, 0), (HALF_PI, 0, 0), -2.8973, 2.8973),
    ((0.0825, 0, 0), (HALF_PI, 0, 0), -3.0718, -0.0698),
    ((-0.0825, 0.384, 0), (-HALF_PI, 0, 0), -2.8973, 2.8973),
    ((0, 0, 0), (HALF_PI, 0, 0), -0.0175, 3.7525),
    ((0.088, 0, 0), (HALF_PI, 0, 0), -2.8973, 2.8973),
]


def panda_urdf() -> str:
    links = "".join(f'<link name="link{i}"/>' for i in range(8))
    joints = "".join(
        f'<joint name="joint{i + 1}" type="revolute"><parent link="link{i}"/><child link="link{i + 1}"/>'
        f'<origin xyz="{" ".join(map(str, xyz))}" rpy="{" ".join(map(str, rpy))}"/><axis xyz="0 0 1"/>'
        f'<limit lower="{lo}" upper="{hi}" effort="87" velocity="2.175"/></joint>'
        for i, (xyz, rpy, lo, hi) in enumerate(PANDA))
    frames = ('<link name="tcp"/><joint name="tcp_joint" type="fixed"><parent link="link7"/><child link="tcp"/>'
              '<origin xyz="0 0 0.2104" rpy="0 0 -0.785398"/></joint>'
              '<link name="camera_optical"/><joint name="camera_joint" type="fixed"><parent link="link7"/>'
              '<child link="camera_optical"/><origin xyz="0.05 -0.05 0.15" rpy="0 0 -0.785398"/></joint>')
    return f'<?xml version="1.0"?><robot name="panda_chain">{links}{joints}{frames}</robot>'


@pytest.fixture(scope="module")
def panda(tmp_path_factory) -> ArmKinematics:
    path = tmp_path_factory.mktemp("panda") / "panda.urdf"
    path.write_text(panda_urdf())
    return ArmKinematics.from_urdf(path, [f"joint{i}" for i in range(1, 8)])


def _reached(kin: ArmKinematics, result, T: np.ndarray) -> bool:
    T_sol = kin.fk(result.q)
    return (np.linalg.norm(T_sol[:3, 3] - T[:3, 3]) <= 1e-4
            and np.linalg.norm(matrix_to_rotvec(T_sol[:3, :3].T @ T[:3, :3])) <= 1e-3)


def test_seven_joints_load_with_their_limits_and_rest_posture(panda):
    assert panda.nq == 7 and panda.jacobian(panda.rest).shape == (6, 7)
    assert np.allclose(panda.rest[3], (-3.0718 - 0.0698) / 2) and np.allclose(panda.rest[0], 0.0)
    qd, qdd = panda.joint_motion(panda.rest, np.array([0.05, 0, 0, 0, 0, 0.1]), np.zeros(6))
    assert qd.shape == (7,) and np.allclose(panda.jacobian(panda.rest) @ qd, [0.05, 0, 0, 0, 0, 0.1], atol=1e-5)


def test_random_reachable_poses_from_a_neutral_start(panda):
    """The issue's goal: ≥ 99 % of random reachable poses from the rest posture, with restarts."""
    rng = np.random.default_rng(0)
    goals = [panda.fk(rng.uniform(panda.lower, panda.upper)) for _ in range(200)]
    plain = [panda.ik(T, panda.rest, max_iter=200) for T in goals]
    restarted = [panda.ik(T, panda.rest, max_iter=200, restarts=8) for T in goals]
    assert all(r.success == _reached(panda, r, T) for r, T in zip(restarted, goals))
    assert all(np.all(r.q >= panda.lower) and np.all(r.q <= panda.upper) for r in restarted)
    rate_plain = np.mean([r.success for r in plain])
    rate = np.mean([r.success for r in restarted])
    assert rate >= 0.99, (rate_plain, rate)
    assert rate >= rate_plain


def test_the_null_space_moves_towards_rest_on_the_way_to_the_goal(panda):
    q = panda.rest + np.array([0.6, 0.3, -0.5, 0.4, 0.5, -0.3, 0.2])
    T = panda.fk(q)
    T[:3, 3] += [0.03, -0.02, 0.02]
    plain = panda.ik(T, q, max_iter=200)
    pulled = panda.ik(T, q, max_iter=200, posture_gain=0.2)
    assert plain.success and pulled.success and _reached(panda, pulled, T)
    assert np.linalg.norm(pulled.q - panda.rest) < np.linalg.norm(plain.q - panda.rest) - 0.05


def test_restarts_are_reproducible_and_unreachable_goals_do_not_raise(panda):
    T = panda.fk(panda.rest)
    T[:3, 3] = [2.0, 0.0, 0.5]
    one, two = panda.ik(T, panda.rest, restarts=4), panda.ik(T, panda.rest, restarts=4)
    assert not one.success and np.array_equal(one.q, two.q)
    assert np.all(one.q >= panda.lower) and np.all(one.q <= panda.upper)
