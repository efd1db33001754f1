"""The approach convention: approach axis, approach frame and grasp orientation, against hand-computed values."""

from __future__ import annotations

import math

import numpy as np

from harvest_bt.method.approach import approach_axis, approach_frame, grasp_orientation
from harvest_bt.method.scheduling import pregrasp_position


def test_the_approach_axis_is_the_horizontal_radial_direction_from_the_base():
    assert np.allclose(approach_axis(np.array([0.6, 0.8, 0.3])), [0.6, 0.8, 0.0])      # |(0.6, 0.8)| = 1
    assert np.allclose(approach_axis(np.array([0.3, -0.4, 0.9])), [0.6, -0.8, 0.0])    # height ignored
    assert np.allclose(approach_axis(np.array([-2.0, 0.0, 0.1])), [-1.0, 0.0, 0.0])
    assert np.array_equal(approach_axis(np.array([0.0, 0.0, 0.5])), [1.0, 0.0, 0.0])   # on the base axis: x_B


def test_the_approach_frame_is_axis_sideways_up():
    assert np.allclose(approach_frame(np.array([0.6, 0.0, 0.5])), np.eye(3))
    # axis +y: sideways = z × y = −x, up = y × (−x) = +z
    assert np.allclose(approach_frame(np.array([0.0, 0.7, 0.4])), [[0, 1, 0], [-1, 0, 0], [0, 0, 1]])
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    F = approach_frame(np.array([0.5 * c, 0.5 * s, 0.2]))
    assert np.allclose(F, [[c, s, 0], [-s, c, 0], [0, 0, 1]])


def test_the_grasp_orientation_points_the_tool_along_the_axis_with_fingers_horizontal_and_x_down():
    # along +x_B: z_E = x_B, x_E = −z_B, y_E = z_E × x_E = +y_B
    assert np.allclose(grasp_orientation(np.array([1.0, 0.0, 0.0])), [[0, 0, 1], [0, 1, 0], [-1, 0, 0]])
    # along +y_B: z_E = y_B, x_E = −z_B, y_E = y × (−z) = −x_B
    assert np.allclose(grasp_orientation(np.array([0.0, 2.0, 0.0])), [[0, -1, 0], [0, 0, 1], [-1, 0, 0]])
    axis = approach_axis(np.array([0.6, 0.3, 0.5]))
    R = grasp_orientation(axis)
    assert np.allclose(R[:, 2], axis) and abs(R[2, 1]) < 1e-12 and np.allclose(R.T @ R, np.eye(3))
    assert np.linalg.det(R) > 0
    # a tilted axis keeps x_E in the vertical plane through it, pointing down
    tilted = np.array([1.0, 0.0, -1.0]) / math.sqrt(2)
    R = grasp_orientation(tilted)
    h = math.sqrt(0.5)
    assert np.allclose(R, [[-h, 0, h], [0, 1, 0], [-h, 0, -h]])


def test_the_grasp_frame_and_the_approach_frame_agree_for_a_horizontal_axis():
    P = np.array([0.55, -0.2, 0.45])
    F, R = approach_frame(P), grasp_orientation(approach_axis(P))
    assert np.allclose(R[:, 2], F[0])     # tool z = approach axis
    assert np.allclose(R[:, 1], F[1])     # fingers open sideways
    assert np.allclose(R[:, 0], -F[2])    # x_E down


def test_the_pregrasp_point_lies_on_the_approach_axis():
    P = np.array([0.6, 0.8, 0.3])
    assert np.allclose(pregrasp_position(P, 0.1), P - 0.1 * approach_axis(P))
