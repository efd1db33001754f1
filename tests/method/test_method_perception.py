"""Eq. (4)–(6): confidence floor, depth-checked harvest pixel, back-projection (hand-computed cases)."""

import numpy as np
import pytest

from harvest_bt.method.perception import (
    backproject,
    camera_to_base,
    filter_by_confidence,
    mask_median_depth,
    select_harvest_pixel,
    transform_point,
    valid_depth,
)
from harvest_bt.types import Detection

K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])
RZ90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def square_scene(shape=(100, 100), rows=(30, 71), cols=(30, 71), z=1.0, background=2.0):
    """A square mask at depth z on a farther background."""
    mask = np.zeros(shape, dtype=bool)
    mask[rows[0] : rows[1], cols[0] : cols[1]] = True
    depth = np.full(shape, background, dtype=np.float32)
    depth[mask] = z
    return mask, depth


def test_confidence_floor_keeps_c_at_least_c_min_in_order():
    dets = [Detection(np.zeros((2, 2), bool), np.zeros(2), c) for c in (0.4, 0.5, 0.9, 0.49)]
    kept = filter_by_confidence(dets, 0.5)
    assert [d.confidence for d in kept] == [0.5, 0.9]


def test_valid_depth_rejects_zero_nan_inf_negative():
    d = np.array([0.0, np.nan, np.inf, -1.0, 0.5], dtype=np.float32)
    assert valid_depth(d).tolist() == [False, False, False, False, True]


def test_median_depth_ignores_invalid_and_outside_pixels():
    depth = np.array([[1.0, 2.0, 3.0], [np.nan, 0.0, 9.0]], dtype=np.float32)
    mask = np.array([[True, True, True], [True, True, False]])
    assert mask_median_depth(depth, mask) == pytest.approx(2.0)


def test_median_depth_none_for_empty_mask_or_all_nan():
    depth = np.full((4, 4), np.nan, dtype=np.float32)
    mask = np.ones((4, 4), dtype=bool)
    assert mask_median_depth(depth, mask) is None
    assert mask_median_depth(np.ones((4, 4), np.float32), np.zeros((4, 4), bool)) is None


def test_consistent_u_is_kept_after_rounding():
    mask, depth = square_scene()
    out = select_harvest_pixel(depth, mask, np.array([40.4, 50.6]), 1.0)
    assert out.tolist() == [40, 51]
    assert out.dtype.kind == "i"
    # Halves round up, whatever the parity.
    assert select_harvest_pixel(depth, mask, np.array([40.5, 49.5]), 1.0).tolist() == [41, 50]


def test_consistent_u_outside_the_mask_is_kept():
    mask, depth = square_scene()
    depth[10, 10] = 1.005  # outside the mask, but within tau_z of z_med
    assert select_harvest_pixel(depth, mask, np.array([10, 10]), 1.0).tolist() == [10, 10]


def test_outlier_at_u_moves_to_deepest_edt_point_of_small_square():
    # 15x15 square, rows/cols 100..114; its centre (107, 107) is the unique EDT maximum (8 px).
    mask, depth = square_scene((200, 200), (100, 115), (100, 115))
    depth[104, 103] = 1.5
    assert select_harvest_pixel(depth, mask, np.array([103, 104]), 1.0).tolist() == [107, 107]


def test_window_limits_the_search_and_ties_go_row_major():
    # 41x41 square (30..70). u = (32, 50), window cols 22..42, rows 40..60. Inside the window
    # EDT = min(col - 29, row - 29, 71 - row) peaks at 13 on col 42 for rows 42..58: first is row 42.
    mask, depth = square_scene()
    depth[50, 32] = 1.5
    assert select_harvest_pixel(depth, mask, np.array([32, 50]), 1.0).tolist() == [42, 42]


def test_depth_term_trades_against_edt():
    # Col 42 at 1.01 m: score 13 - 200*0.01 = 11 < 12, the EDT of col 41 (rows 41..59): first (41, 41).
    mask, depth = square_scene()
    depth[50, 32] = 1.5
    depth[30:71, 42] = 1.01
    assert select_harvest_pixel(depth, mask, np.array([32, 50]), 1.0).tolist() == [41, 41]


def test_argmax_restricted_to_tau_z_pixels():
    # Every window pixel but one is 2 cm off (> tau_z): that one wins despite its small EDT.
    mask, depth = square_scene()
    depth[40:61, 30:43] = 1.02
    depth[60, 30] = 1.0
    assert select_harvest_pixel(depth, mask, np.array([32, 50]), 1.0).tolist() == [30, 60]


def test_fruit_dropped_when_no_window_pixel_is_consistent():
    mask, depth = square_scene()
    depth[40:61, 30:43] = 1.02
    assert select_harvest_pixel(depth, mask, np.array([32, 50]), 1.0) is None


def test_u_outside_image_searches_the_clipped_window():
    # Mask on the left image edge (cols 0..20, rows 40..60); the image edge is not non-mask, so
    # EDT = min(21 - col, row - 39, 61 - row): 11 on row 50 for every col of the clipped window 0..5.
    mask, depth = square_scene(rows=(40, 61), cols=(0, 21))
    assert select_harvest_pixel(depth, mask, np.array([-5.0, 50.0]), 1.0).tolist() == [0, 50]


def test_u_far_outside_image_is_dropped():
    mask, depth = square_scene()
    assert select_harvest_pixel(depth, mask, np.array([-100.0, 50.0]), 1.0) is None


def test_empty_mask_or_all_nan_depth_is_dropped():
    mask, depth = square_scene()
    assert select_harvest_pixel(depth, np.zeros_like(mask), np.array([5, 5]), 1.0) is None
    nan_depth = np.full_like(depth, np.nan)
    assert select_harvest_pixel(nan_depth, mask, np.array([50, 50]), 1.0) is None


def test_backproject_principal_row():
    np.testing.assert_allclose(backproject(np.array([420, 240]), 1.0, K), [0.2, 0.0, 1.0])
    np.testing.assert_allclose(backproject(np.array([320, 340]), 2.0, K), [0.0, 0.4, 2.0])


def test_transform_point_with_90_degree_rotation():
    T = np.eye(4)
    T[:3, :3] = RZ90
    T[:3, 3] = [0.1, 0.2, 0.3]
    np.testing.assert_allclose(transform_point(T, [0.2, 0.0, 1.0]), [0.1, 0.4, 1.3])
    # A camera looking along base +x: x_C = -y_B, y_C = -z_B, z_C = +x_B.
    T[:3, :3] = [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]
    np.testing.assert_allclose(transform_point(T, [0.2, 0.0, 1.0]), [1.1, 0.0, 0.3])


def test_camera_to_base_composes_fk_and_hand_eye():
    T_BE = np.eye(4)
    T_BE[:3, :3] = RZ90
    T_BE[:3, 3] = [0.5, 0.0, 0.4]
    T_EC = np.eye(4)
    T_EC[:3, 3] = [0.1, 0.0, 0.0]  # camera 10 cm along E's x, which is base +y after Rz(90)
    T_BC = camera_to_base(T_BE, T_EC)
    np.testing.assert_allclose(T_BC[:3, :3], RZ90)
    np.testing.assert_allclose(T_BC[:3, 3], [0.5, 0.1, 0.4])
