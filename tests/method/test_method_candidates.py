"""Eq. (4)–(7) composed by build_candidates: filtering, drops, u*, P_B and φ on a hand-built frame."""

import numpy as np
import pytest

from harvest_bt.method.candidates import build_candidates
from harvest_bt.method.occlusion import occlusion_index
from harvest_bt.method.perception import backproject, mask_median_depth, select_harvest_pixel, transform_point
from harvest_bt.types import Detection, RGBDFrame

H, W = 480, 640
K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])
T_BC = np.eye(4)
T_BC[:3, 3] = [0.1, 0.0, 0.0]


def box(rows, cols):
    m = np.zeros((H, W), dtype=bool)
    m[rows[0] : rows[1], cols[0] : cols[1]] = True
    return m


def scene():
    """Five detections on a 2 m background; see the test for what becomes of each."""
    depth = np.full((H, W), 2.0, dtype=np.float32)
    a = box((200, 220), (400, 420))  # 20x20 at 1 m: boundary 76 px
    depth[a] = 1.0
    b = box((200, 220), (420, 430))  # right of A, confidence too low; its pixels read as background
    c = box((200, 220), (390, 400))  # left of A, confident, but no depth at all
    depth[c] = np.nan
    d = box((300, 315), (100, 115))  # 15x15 at 0.8 m with a depth outlier at u
    depth[d] = 0.8
    depth[304, 103] = 1.2
    e = box((100, 160), (100, 160))  # 60x60 at 0.9 m; the 26x26 corner around u is 5 cm off
    depth[e] = 0.9
    depth[100:126, 100:126] = 0.95
    dets = [
        Detection(a, np.array([410.0, 210.0]), 0.9, source_id=0),
        Detection(b, np.array([425.0, 210.0]), 0.3, source_id=1),
        Detection(c, np.array([395.0, 210.0]), 0.8, source_id=2),
        Detection(d, np.array([103.0, 304.0]), 0.7, source_id=3),
        Detection(e, np.array([110.0, 110.0]), 0.6, source_id=4),
    ]
    return RGBDFrame(rgb=np.zeros((H, W, 3), np.uint8), depth=depth, K=K), dets


def test_build_candidates_end_to_end():
    frame, dets = scene()
    cands = build_candidates(frame, dets, T_BC)
    # B: below c_min. C: no valid depth. E: no depth-consistent pixel in the window around u.
    assert [c.source_id for c in cands] == [0, 3]
    a, d = cands
    assert a.detection is dets[0] and a.priority is None
    assert a.u_star.tolist() == [410, 210] and a.z_med == pytest.approx(1.0)
    np.testing.assert_allclose(a.P_C, [0.18, -0.06, 1.0], atol=1e-6)
    np.testing.assert_allclose(a.P_B, [0.28, -0.06, 1.0], atol=1e-6)
    # C still occludes A (left column 20 + 2 px of the top and bottom rows within 3 px); B does not.
    assert a.phi == pytest.approx(24 / 76)
    # D: the outlier at u moves u* to the square's centre, the unique EDT maximum.
    assert d.u_star.tolist() == [107, 307] and d.phi == 0.0
    np.testing.assert_allclose(d.P_C, [0.8 * -213 / 500, 0.8 * 67 / 500, 0.8], atol=1e-6)


def test_compute_occlusion_off_and_empty_input():
    frame, dets = scene()
    assert [c.phi for c in build_candidates(frame, dets, T_BC, compute_occlusion=False)] == [0.0, 0.0]
    assert build_candidates(frame, [], T_BC) == []
    assert build_candidates(frame, [Detection(np.zeros((H, W), bool), np.zeros(2), 0.9)], T_BC) == []


def test_all_nan_depth_drops_everything():
    frame, dets = scene()
    frame.depth = np.full((H, W), np.nan, dtype=np.float32)
    assert build_candidates(frame, dets, T_BC) == []


def test_crops_give_the_full_frame_answer_at_image_edges():
    # Fruits cut by the image edges, overlapping, with u off the image or at an outlier: the cropped
    # pipeline must agree with the public functions applied to the full frame.
    rng = np.random.default_rng(1)
    rows, cols = np.mgrid[0:H, 0:W]
    depth = np.full((H, W), 1.5, dtype=np.float32)
    depth[rng.random((H, W)) < 0.05] = 0.0
    specs = [  # (centre row, col), radius, depth, u
        ((5, 10), 30, 0.6, (-3.0, 8.0)),
        ((40, 30), 25, 0.62, (45.0, 30.0)),
        ((475, 630), 35, 0.7, (635.0, 479.4)),
    ]
    masks = []
    for (cy, cx), rad, z, _ in specs:
        m = (rows - cy) ** 2 + (cols - cx) ** 2 <= rad**2
        depth[m & (depth > 0)] = z
        masks.append(m)
    depth[30, 45] = 1.2
    depth[0:20, 40:70] = 0.5  # foliage
    dets = [Detection(m, np.array(u), 0.9) for m, (_, _, _, u) in zip(masks, specs)]
    frame = RGBDFrame(rgb=np.zeros((H, W, 3), np.uint8), depth=depth, K=K)
    cands = build_candidates(frame, dets, T_BC)
    assert len(cands) == 3
    for i, c in enumerate(cands):
        z_med = mask_median_depth(depth, masks[i])
        u_star = select_harvest_pixel(depth, masks[i], dets[i].u, z_med)
        others = [m for j, m in enumerate(masks) if j != i]
        assert c.z_med == z_med
        assert c.u_star.tolist() == u_star.tolist()
        P_B = transform_point(T_BC, backproject(u_star, depth[u_star[1], u_star[0]], K))
        np.testing.assert_allclose(c.P_B, P_B)
        assert c.phi == occlusion_index(masks[i], others, depth, z_med)
    assert cands[1].u_star.tolist() != [45, 30]  # the outlier forced a window search
