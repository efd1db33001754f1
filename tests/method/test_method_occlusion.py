"""Eq. (7): inner boundary, occluder set and occlusion index on shapes counted by hand."""

import numpy as np
import pytest

from harvest_bt.method.occlusion import inner_boundary, occluder_set, occlusion_index


def disk(shape, centre, radius):
    rows, cols = np.mgrid[0 : shape[0], 0 : shape[1]]
    return (rows - centre[0]) ** 2 + (cols - centre[1]) ** 2 <= radius**2


def box(shape, rows, cols):
    m = np.zeros(shape, dtype=bool)
    m[rows[0] : rows[1], cols[0] : cols[1]] = True
    return m


SHAPE = (40, 40)
SQUARE = box(SHAPE, (10, 20), (10, 20))  # 10x10: boundary = 4*10 - 4 = 36 pixels


def test_boundary_of_radius_one_disk_is_its_four_arms():
    m = disk((9, 9), (4, 4), 1)  # a plus sign: the centre has all 4 neighbours inside
    b = inner_boundary(m)
    assert np.count_nonzero(b) == 4
    assert not b[4, 4]


def test_boundary_of_radius_two_disk():
    # 13 pixels (rows of 1, 3, 5, 3, 1); the centre and its 4 neighbours are interior: 8 on the boundary.
    b = inner_boundary(disk((9, 9), (4, 4), 2))
    assert np.count_nonzero(b) == 8
    assert not b[4, 4] and not b[3, 4] and b[3, 3]


def test_boundary_of_full_square_and_single_pixel():
    assert np.count_nonzero(inner_boundary(box((9, 9), (3, 6), (3, 6)))) == 8
    single = box((5, 5), (2, 3), (2, 3))
    assert inner_boundary(single).tolist() == single.tolist()
    assert not inner_boundary(np.zeros((5, 5), bool)).any()


def test_image_edge_is_not_boundary():
    m = box((10, 10), (0, 10), (0, 3))  # left three columns, full height
    b = inner_boundary(m)
    assert b[:, 2].all() and not b[:, :2].any()
    assert np.count_nonzero(b) == 10


def test_occluder_set_members():
    depth = np.full(SHAPE, 1.5, dtype=np.float32)  # background behind the fruit
    depth[SQUARE] = 1.0
    other = box(SHAPE, (10, 20), (18, 25))  # overlaps the square on cols 18..19
    depth[0:3, 0:3] = 0.98  # foliage in front
    depth[30:33, 30:33] = 0.995  # nearer, but by less than delta
    depth[35, 35] = 0.0  # no depth
    omega = occluder_set(SQUARE, [other], depth, z_med=1.0, delta=0.01)
    assert omega[0:3, 0:3].all()
    assert omega[10:20, 20:25].all()
    assert not omega[SQUARE].any()  # the overlap belongs to the fruit itself
    assert not omega[30:33, 30:33].any() and not omega[35, 35]
    assert np.count_nonzero(omega) == 9 + 50


def test_neighbour_touching_one_side():
    # Neighbour on cols 20..24 beside the square's right column. Within r = 3 of it: the right column
    # (10) and cols 17, 18 of the top and bottom rows (distance 3 and 2): 14 of 36.
    neighbour = box(SHAPE, (10, 20), (20, 25))
    depth = np.full(SHAPE, 1.5, dtype=np.float32)
    assert occlusion_index(SQUARE, [neighbour], depth, 1.0, r=3) == pytest.approx(14 / 36)
    assert occlusion_index(SQUARE, [neighbour], depth, 1.0, r=1) == pytest.approx(10 / 36)
    # Ω and ∂M are disjoint, so without dilation nothing is counted.
    assert occlusion_index(SQUARE, [neighbour], depth, 1.0, r=0) == 0.0


def test_dilation_is_a_euclidean_disk():
    depth = np.full(SHAPE, 1.5, dtype=np.float32)
    # One occluder pixel at (9, 22): the nearest boundary pixel (10, 19) is √10 > 3 px away.
    assert occlusion_index(SQUARE, [box(SHAPE, (9, 10), (22, 23))], depth, 1.0, r=3) == 0.0
    # At (9, 21): (10, 19) is √5 and (11, 19) √8 px away; (10, 18) and (12, 19) are √10 and √13.
    assert occlusion_index(SQUARE, [box(SHAPE, (9, 10), (21, 22))], depth, 1.0, r=3) == pytest.approx(2 / 36)


def test_neighbour_farther_than_r_is_not_counted():
    neighbour = box(SHAPE, (10, 20), (24, 28))  # 5 px from the right column
    depth = np.full(SHAPE, 1.5, dtype=np.float32)
    assert occlusion_index(SQUARE, [neighbour], depth, 1.0, r=3) == 0.0
    assert occlusion_index(SQUARE, [neighbour], depth, 1.0, r=5) == pytest.approx(10 / 36)


def test_foliage_in_front_counts_background_behind_does_not():
    delta = 0.01
    depth = np.full(SHAPE, 1.5, dtype=np.float32)  # background farther than the fruit: not counted
    depth[SQUARE] = 1.0
    depth[10:20, 5:10] = 1.0 - 2 * delta  # a leaf beside the left side, in front of the fruit
    depth[5:10, 10:20] = 0.0  # no depth above the top row: not counted
    assert occlusion_index(SQUARE, [], depth, 1.0, delta=delta, r=3) == pytest.approx(14 / 36)
    depth[10:20, 5:10] = 1.0 - delta / 2  # nearer by less than delta: not an occluder
    assert occlusion_index(SQUARE, [], depth, 1.0, delta=delta, r=3) == 0.0


def test_mask_in_image_corner():
    # Square rows/cols 0..9 in the corner; image-edge pixels are not boundary, so ∂M is row 9 and
    # col 9: 19 pixels. Neighbour on cols 10..14: col 9 (10) + row 9's cols 7, 8 (2) are within 3 px.
    mask = box(SHAPE, (0, 10), (0, 10))
    neighbour = box(SHAPE, (0, 10), (10, 15))
    depth = np.full(SHAPE, 1.5, dtype=np.float32)
    assert occlusion_index(mask, [neighbour], depth, 1.0, r=3) == pytest.approx(12 / 19)


def test_fully_surrounded_and_degenerate_masks():
    ring_depth = np.full(SHAPE, 0.5, dtype=np.float32)  # everything around is nearer foliage
    ring_depth[SQUARE] = 1.0
    assert occlusion_index(SQUARE, [], ring_depth, 1.0) == 1.0
    assert occlusion_index(np.zeros(SHAPE, bool), [SQUARE], ring_depth, 1.0) == 0.0
    full = np.ones(SHAPE, dtype=bool)  # no boundary at all
    assert occlusion_index(full, [], ring_depth, 1.0) == 0.0


def test_all_nan_depth_counts_only_other_masks():
    depth = np.full(SHAPE, np.nan, dtype=np.float32)
    neighbour = box(SHAPE, (10, 20), (20, 25))
    assert occlusion_index(SQUARE, [], depth, 1.0) == 0.0
    assert occlusion_index(SQUARE, [neighbour], depth, 1.0) == pytest.approx(14 / 36)
