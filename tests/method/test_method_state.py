"""Eq. (9) layout, the end-effector state x_t, and the SE(3) helpers behind them (docs/design.md §3)."""

import numpy as np
import pytest

from harvest_bt.method.state import ee_state, harvest_point_state
from harvest_bt.method.transforms import (
    apply_action,
    matrix_to_pose,
    matrix_to_rotvec,
    pose_to_matrix,
    rotvec_to_matrix,
)

RZ90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
RX90 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def test_harvest_point_state_layout():
    e = harvest_point_state([1.0, 2.0, 3.0], [0.5, 0.5, 0.5], True, 0.9)
    assert e.shape == (8,) and e.dtype == np.float32
    np.testing.assert_allclose(e, [0.5, 1.5, 2.5, 1.0, 2.0, 3.0, 1.0, 0.9], rtol=1e-6)
    assert harvest_point_state([1.0, 2.0, 3.0], [0.5, 0.5, 0.5], False, 0.9)[6] == 0.0


def test_ee_state_from_matrix_or_rotvec():
    expected = [0.1, 0.2, 0.3, 0.0, 0.0, np.pi / 2, 0.7]
    for rot in (RZ90, np.array([0.0, 0.0, np.pi / 2])):
        x = ee_state([0.1, 0.2, 0.3], rot, 0.7)
        assert x.shape == (7,) and x.dtype == np.float32
        np.testing.assert_allclose(x, expected, rtol=1e-6, atol=1e-7)


def test_ee_state_rejects_other_shapes():
    with pytest.raises(ValueError):
        ee_state(np.zeros(3), np.zeros(4), 0.0)


def test_rotvec_matrix_round_trip():
    np.testing.assert_allclose(rotvec_to_matrix([0.0, 0.0, np.pi / 2]), RZ90, atol=1e-12)
    np.testing.assert_allclose(matrix_to_rotvec(RX90), [np.pi / 2, 0.0, 0.0], atol=1e-12)
    T = pose_to_matrix([0.1, 0.2, 0.3], [0.0, 0.0, np.pi / 2])
    np.testing.assert_allclose(T[:3, :3], RZ90, atol=1e-12)
    p, r = matrix_to_pose(T)
    np.testing.assert_allclose(p, [0.1, 0.2, 0.3])
    np.testing.assert_allclose(r, [0.0, 0.0, np.pi / 2], atol=1e-12)


def test_apply_action_adds_position_and_left_multiplies_rotation():
    T = pose_to_matrix([0.1, 0.2, 0.3], [np.pi / 2, 0.0, 0.0])  # R = Rx(90)
    T2 = apply_action(T, [0.01, 0.0, -0.02, 0.0, 0.0, np.pi / 2, 1.0])  # Δr = Rz(90) in the base
    np.testing.assert_allclose(T2[:3, 3], [0.11, 0.2, 0.28])
    # Rz(90)·Rx(90), by hand; Rx(90)·Rz(90) would be [[0,-1,0],[0,0,-1],[1,0,0]].
    np.testing.assert_allclose(T2[:3, :3], [[0, 0, 1], [1, 0, 0], [0, 1, 0]], atol=1e-12)
    np.testing.assert_allclose(T2[3], [0, 0, 0, 1])
