"""IK of a redundant (7-joint) arm, the shipped Franka Panda: the 6×7 Jacobian, the null space pulling
towards mid-range, restarts that are reproducible (round trips to random poses: test_other_arms.py)."""

from __future__ import annotations

import numpy as np
import pytest

from harvest_bt.method.transforms import matrix_to_rotvec
from harvest_bt.motion.config import ARMS_DIR, load_arm
from harvest_bt.motion.kinematics import ArmKinematics



@pytest.fixture(scope="module")
def panda() -> ArmKinematics:
    """The shipped Franka Panda (harvest_bt/arms/panda, from example-robot-data)."""
    return load_arm(ARMS_DIR / "panda" / "arm.yaml").kinematics


def _reached(kin: ArmKinematics, result, T: np.ndarray) -> bool:
    T_sol = kin.fk(result.q)
    return (np.linalg.norm(T_sol[:3, 3] - T[:3, 3]) <= 1e-4
            and np.linalg.norm(matrix_to_rotvec(T_sol[:3, :3].T @ T[:3, :3])) <= 1e-3)


def test_seven_joints_load_with_their_limits_and_rest_posture(panda):
    assert panda.nq == 7 and panda.jacobian(panda.rest).shape == (6, 7)
    assert np.allclose(panda.rest[3], (-3.0718 - 0.0698) / 2) and np.allclose(panda.rest[0], 0.0)
    qd, qdd = panda.joint_motion(panda.rest, np.array([0.05, 0, 0, 0, 0, 0.1]), np.zeros(6))
    assert qd.shape == (7,) and np.allclose(panda.jacobian(panda.rest) @ qd, [0.05, 0, 0, 0, 0, 0.1], atol=1e-5)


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
