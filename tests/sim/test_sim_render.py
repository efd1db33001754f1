"""Wrist-camera rendering of the simulated canopy: RGB-D with D405-like depth, segmentation, ground truth."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from harvest_bt.drivers.sim.groundtruth import (  # noqa: E402
    annotated_harvest_point,
    ground_truth,
    project_points,
    projected_disc,
)
from harvest_bt.drivers.sim.home import home_q  # noqa: E402
from harvest_bt.drivers.sim.presets import preset  # noqa: E402
from harvest_bt.drivers.sim.render import CameraConfig, SimRenderer  # noqa: E402
from harvest_bt.drivers.sim.world import SimWorld  # noqa: E402
from harvest_bt.types import RGBDFrame  # noqa: E402


@pytest.fixture(scope="module")
def world():
    return SimWorld(preset("sparse"))


@pytest.fixture(scope="module")
def renderer(world):
    r = SimRenderer(world)
    yield r
    r.close()


@pytest.fixture(scope="module")
def frame(world, renderer):
    world.reset()
    world.step(5)
    return renderer.render()


@pytest.fixture(scope="module")
def truth(world, frame):
    return {t.fruit_id: t for t in ground_truth(world, frame)}


def test_shapes_and_dtypes(frame, world):
    cfg = world.camera_config
    h, w = cfg.height, cfg.width
    assert (h, w) == (480, 640)
    assert frame.rgb.shape == (h, w, 3) and frame.rgb.dtype == np.uint8
    assert frame.depth.shape == (h, w) and frame.depth.dtype == np.float32
    assert frame.depth_true.shape == (h, w) and frame.depth_true.dtype == np.float32
    assert frame.segmentation.shape == (h, w) and frame.segmentation.dtype == np.int32
    assert frame.leaf_mask.shape == (h, w) and frame.leaf_mask.dtype == bool
    assert np.allclose(frame.K, cfg.K) and frame.K[0, 0] == pytest.approx(386.0)
    assert np.allclose(frame.T_BC, world.camera_pose())
    assert frame.stamp == pytest.approx(world.time)
    assert frame.rgb.std() > 10  # not a blank image
    f = frame.to_frame()
    assert isinstance(f, RGBDFrame) and f.depth is frame.depth and np.allclose(f.T_BC, frame.T_BC)


def test_depth_is_clipped_to_the_camera_range(frame, world):
    cfg = world.camera_config
    for d in (frame.depth, frame.depth_true):
        assert np.all(np.isfinite(d))
        assert not np.any((d > 0) & (d < cfg.near))
        assert not np.any(d > cfg.far)
        assert np.mean(d == 0) > 0.05  # the sky (far plane) and the edges have no depth
    # The gripper's fingers are partly nearer than 7 cm: clipped, not reported as depth.
    assert np.count_nonzero(frame.depth_true > 0) > 0.3 * frame.depth.size


def test_depth_noise_and_edge_holes(frame, world):
    both = (frame.depth > 0) & (frame.depth_true > 0)
    err = frame.depth[both] - frame.depth_true[both]
    z = frame.depth_true[both]
    assert abs(err.mean()) < 1e-4
    assert np.std(err / (z * z)) == pytest.approx(world.camera_config.depth_noise, rel=0.1)
    holes = (frame.depth_true > 0) & (frame.depth == 0)
    assert holes.any()
    # Holes sit on depth discontinuities (fruit outlines against the background, for one).
    for t in (frame.segmentation >= 0,):
        inner = t & holes
        assert inner.any()


def test_segmentation_ids_are_the_fruit_ids(frame, world):
    ids = set(np.unique(frame.segmentation).tolist()) - {-1}
    assert ids == set(world.fruit_ids)  # every sparse fruit is in view from the home pose
    assert np.all(frame.segmentation >= -1)
    # Each fruit's pixels are orange in the colour image.
    for i in ids:
        rgb = frame.rgb[frame.segmentation == i].mean(axis=0)
        assert rgb[0] > rgb[1] > rgb[2]
    assert not np.any(frame.leaf_mask & (frame.segmentation >= 0))


def test_fruit_silhouette_matches_its_projection(frame, world, truth):
    # Intrinsics, camera pose and frame conventions together: the rendered mask of a free fruit is its
    # exactly projected disc.
    R, t = frame.T_BC[:3, :3], frame.T_BC[:3, 3]
    checked = 0
    for i, tr in truth.items():
        if tr.visible_fraction < 0.95:
            continue
        disc = projected_disc((world.fruit_centre(i) - t) @ R, world.fruit_radius(i), frame.K, frame.segmentation.shape)
        mask = frame.segmentation == i
        iou = np.count_nonzero(disc & mask) / np.count_nonzero(disc | mask)
        assert iou > 0.95
        checked += 1
    assert checked >= 3


def test_depth_at_a_fruits_projected_centre(frame, world, truth):
    R, t = frame.T_BC[:3, :3], frame.T_BC[:3, 3]
    checked = 0
    for i, tr in truth.items():
        if tr.visible_fraction < 0.95:
            continue
        c = world.fruit_centre(i)
        r = world.fruit_radius(i)
        c_C = (c - t) @ R
        uv, _ = project_points(c, frame.K, frame.T_BC)
        u, v = uv[0]
        ui, vi = int(round(u)), int(round(v))
        assert frame.segmentation[vi, ui] == i
        dist = np.linalg.norm(c_C)
        expected = (dist - r) * c_C[2] / dist  # along the ray through the centre, then its z
        assert frame.depth_true[vi, ui] == pytest.approx(expected, abs=2e-3)
        z = frame.depth[vi - 1 : vi + 2, ui - 1 : ui + 2]
        assert np.median(z[z > 0]) == pytest.approx(expected, abs=2e-3 + 4 * 0.001 * expected**2)
        assert c_C[2] - r == pytest.approx(expected, abs=0.01)  # ≈ distance along the axis − radius
        checked += 1
    assert checked >= 3


def test_harvest_point_projects_into_its_fruit_mask_when_unoccluded(truth, frame, world):
    checked = 0
    for i, tr in truth.items():
        assert tr.visible_mask.sum() == tr.visible_pixels
        hp = annotated_harvest_point(world.fruit_centre(i), world.fruit_radius(i), world.fruit_stem_anchor(i))
        assert np.allclose(hp, tr.harvest_point_B)
        if tr.visible_fraction > 0.95:
            u, v = np.floor(tr.harvest_point_px + 0.5).astype(int)
            assert tr.visible_mask[v, u]
            assert tr.harvest_point_visible
            assert tr.phi < 0.1
            checked += 1
    assert checked >= 3


def test_ground_truth_lists_only_fruits_on_the_tree(world, renderer):
    world.reset()
    world.place_fruit(0, [0.02, -0.45, 0.5])
    out = renderer.render()
    ids = [t.fruit_id for t in ground_truth(world, out)]
    assert 0 not in ids and ids == sorted(ids) and len(ids) == len(world.fruit_ids) - 1
    world.reset()


def test_a_partly_hidden_fruit_has_a_lower_visible_fraction_and_higher_phi():
    world = SimWorld(preset("dense"))
    with SimRenderer(world) as r:
        out = r.render()
    truths = ground_truth(world, out)
    assert any(t.phi > 0.5 for t in truths)
    for t in truths:
        assert 0.0 <= t.phi <= 1.0 and 0.0 < t.visible_fraction <= 1.0
    assert out.leaf_mask.any()
    # Occluded fruits see less of their disc than free ones.
    worst = max(truths, key=lambda t: t.phi)
    assert worst.visible_fraction < 0.8


def test_custom_intrinsics_are_honoured():
    cfg = CameraConfig(width=320, height=240, fx=200.0, fy=210.0, cx=150.0, cy=125.0, depth_noise=0.0, edge_holes=0)
    world = SimWorld(preset("sparse"), camera=cfg)
    with SimRenderer(world) as r:
        out = r.render()
    assert out.rgb.shape == (240, 320, 3)
    assert np.allclose(out.depth, out.depth_true)
    R, t = out.T_BC[:3, :3], out.T_BC[:3, 3]
    ious = []
    for i in world.fruit_ids:
        mask = out.segmentation == i
        if mask.sum() < 50:
            continue
        disc = projected_disc((world.fruit_centre(i) - t) @ R, world.fruit_radius(i), out.K, mask.shape)
        ious.append(np.count_nonzero(disc & mask) / np.count_nonzero(disc | mask))
    assert max(ious) > 0.93
    assert np.allclose(home_q(), world.arm_q())
