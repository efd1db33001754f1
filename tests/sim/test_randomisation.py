"""render-frames' domain randomisation (drivers/sim/randomisation.py, scene_draw.py, image_randomiser.py,
dressing.py): seeded, within its ranges, the physics untouched, hard negatives and scenery never
labelled, photometric transforms and background photos changing pixels only."""

from __future__ import annotations

import colorsys
from dataclasses import replace

import cv2
import mujoco
import numpy as np
import pytest

from harvest_bt.drivers.sim.dressing import PREFIX, SCENERY_BODY, cube_directions
from harvest_bt.drivers.sim.generator import generate_layout
from harvest_bt.drivers.sim.groundtruth import ground_truth
from harvest_bt.drivers.sim.home import home_q
from harvest_bt.drivers.sim.image_randomiser import ImageRandomiser, frame_seed
from harvest_bt.drivers.sim.profile import WORKSPACE
from harvest_bt.drivers.sim.randomisation import RandomisationRanges
from harvest_bt.drivers.sim.render import SimRenderer
from harvest_bt.drivers.sim.scene_draw import draw_scene, scene_from_config
from harvest_bt.drivers.sim.world import SimWorld

#: no photometric transform applies
NO_PHOTOMETRIC = {name: 0.0 for name in RandomisationRanges().as_dict() if name.startswith("p_")}


@pytest.fixture(scope="module")
def layout():
    return generate_layout(7, leaf_density=0.4)


def _hue_distance(a: float, b: float) -> float:
    d = abs(a - b) % 1.0
    return min(d, 1.0 - d)


def test_same_seed_same_scene_other_seed_other_scene(layout):
    a, b, c = draw_scene(layout, 3), draw_scene(layout, 3), draw_scene(layout, 4)
    assert a.appearance == b.appearance and a.layout == b.layout and a.dressing == b.dressing
    assert all(np.array_equal(x.pixels, y.pixels) for x, y in zip(a.dressing.textures, b.dressing.textures))
    assert a.appearance != c.appearance and a.dressing.record != c.dressing.record
    assert scene_from_config({"seed": 3}, layout, 99).dressing == a.dressing
    assert scene_from_config({}, layout, 3).dressing == a.dressing   # no seed: the run's


def test_scene_draws_stay_in_their_ranges(layout):
    r = RandomisationRanges()
    kinds_seen = set()
    for seed in range(24):
        scene = draw_scene(layout, seed, r)
        record, look = scene.dressing.record, scene.appearance
        kind = r.fruit_colours[record["fruit_colour"]]
        kinds_seen.add(record["fruit_colour"])
        assert r.sun_elevation[0] <= record["sun_elevation"] <= r.sun_elevation[1]
        assert scene.dressing.sun_castshadow == record["sunny"]
        for name in ("wires", "posts", "background_trees"):
            assert getattr(r, name)[0] <= record[name] <= getattr(r, name)[1]
        assert record["negatives"]["round"] <= r.round_negatives[1]
        assert record["negatives"]["patch"] <= r.fruit_patches[1]
        scales = [scene.layout.fruits[i].radius / f.radius for i, f in enumerate(layout.fruits)]
        assert all(r.fruit_scale[0] * (1 - r.fruit_scale_spread) - 1e-9 <= s <= r.fruit_scale[1] * (1 + r.fruit_scale_spread) + 1e-9
                   for s in scales)
        for f in layout.fruits:
            h, s, v = colorsys.rgb_to_hsv(*look.fruit_rgba[f.id][:3])
            centre = (kind.hue[0] + kind.hue[1]) / 2
            assert _hue_distance(h, centre) <= (kind.hue[1] - kind.hue[0]) / 2 + r.fruit_hue_spread + 1e-6
            assert kind.value[0] - r.fruit_value_spread - 1e-6 <= v <= min(1.0, kind.value[1] + r.fruit_value_spread) + 1e-6
            assert r.fruit_elongation[0] <= look.fruit_elongation[f.id] <= r.fruit_elongation[1]
    assert len(kinds_seen) >= 4   # red, green, yellow, orange and bicoloured all come up
    fixed = draw_scene(layout, 5, replace(r, sun_elevation=(30.0, 30.0), sunny_share=1.0, wires=(2, 2)))
    assert fixed.dressing.record["sun_elevation"] == 30.0 and fixed.dressing.sun_castshadow
    assert fixed.dressing.record["wires"] == 2


def test_ranges_round_trip_and_one_line_errors():
    r = RandomisationRanges()
    assert RandomisationRanges.from_dict(r.as_dict()) == r
    other = RandomisationRanges.from_dict({"wires": [1, 2], "fruit_colours": {"red": {"weight": 0.0}}})
    assert other.wires == (1, 2) and other.fruit_colours["red"].weight == 0.0
    assert other.fruit_colours["red"].hue == r.fruit_colours["red"].hue
    with pytest.raises(ValueError, match="unknown range 'sun'"):
        RandomisationRanges.from_dict({"sun": 1})
    with pytest.raises(ValueError, match="wires must be two integers"):
        RandomisationRanges.from_dict({"wires": [0.5, 2]})
    with pytest.raises(ValueError, match=r"sun_elevation must be \[low, high\]"):
        RandomisationRanges.from_dict({"sun_elevation": [50, 10]})
    with pytest.raises(ValueError, match="is a new kind"):
        RandomisationRanges.from_dict({"fruit_colours": {"pear": {"weight": 1.0}}})


def test_cube_map_directions_are_seamless():
    """Neighbouring texels across a face edge point almost the same way (MuJoCo's face layout)."""
    n = 16
    d = cube_directions(n)
    assert np.allclose(np.linalg.norm(d, axis=-1), 1.0)
    step = 2.5 * np.pi / 2 / n                        # a bit more than one texel's angle
    for face in range(6):
        for edge in (d[face, 0], d[face, -1], d[face, :, 0], d[face, :, -1]):
            others = d[np.arange(6) != face].reshape(-1, 3)
            nearest = np.max(edge @ others.T, axis=1)
            assert np.all(np.arccos(np.clip(nearest, -1, 1)) < step)


def _step(world: SimWorld, steps: int) -> np.ndarray:
    q = np.array(home_q())
    world.data.ctrl[world._arm_pos_act] = q + np.array([0.3, -0.2, 0.2, 0.1, 0.3, -0.2])
    world.data.ctrl[world._grip_act] = 0.0
    world.step(steps)
    return np.concatenate([world.data.qpos, world.data.qvel])


def test_the_dressing_leaves_the_physics_and_the_canopy_ids_unchanged(layout):
    scene = draw_scene(layout, 11, RandomisationRanges(round_negatives=(4, 4), leaf_clusters=(2, 2), fruit_patches=(2, 2)))
    plain = SimWorld(scene.layout, appearance=scene.appearance)
    dressed = SimWorld(scene.layout, appearance=scene.appearance, dressing=scene.dressing)
    m, md = plain.model, dressed.model
    assert [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in range(m.ngeom)] == \
        [mujoco.mj_id2name(md, mujoco.mjtObj.mjOBJ_GEOM, g) for g in range(m.ngeom)]
    assert m.nbody + 1 == md.nbody and md.body(SCENERY_BODY).id == m.nbody
    extra = np.arange(m.ngeom, md.ngeom)
    assert extra.size > 0 and np.all(md.geom_contype[extra] == 0) and np.all(md.geom_conaffinity[extra] == 0)
    assert np.array_equal(_step(plain, 300), _step(dressed, 300))   # bit for bit
    # the scenery stands outside the arm's workspace (the hard negatives are among the leaves)
    low, high = WORKSPACE
    for g in extra:
        name = mujoco.mj_id2name(md, mujoco.mjtObj.mjOBJ_GEOM, int(g))
        if "negative" in name or name == f"{PREFIX}ground":
            continue
        pos, half = dressed.data.geom_xpos[g], md.geom_rbound[g]
        inside = np.all(pos + half > low) and np.all(pos - half < high)
        assert not inside or name.startswith(f"{PREFIX}wire"), name
        if name.startswith(f"{PREFIX}wire"):
            assert pos[0] > high[0]


def test_hard_negatives_and_scenery_are_never_labelled(layout):
    ranges = RandomisationRanges(round_negatives=(4, 4), leaf_clusters=(3, 3), fruit_patches=(3, 3))
    scene = draw_scene(layout, 2, ranges)
    world = SimWorld(scene.layout, appearance=scene.appearance, dressing=scene.dressing)
    dressing_geoms = np.flatnonzero(world.model.geom_bodyid == world.model.body(SCENERY_BODY).id)
    assert np.all(world.geom_fruit_id[dressing_geoms] == -1) and not world.leaf_geom_mask[dressing_geoms].any()
    with SimRenderer(world) as renderer:
        out = renderer.render()
        renderer.renderer.update_scene(world.data, camera=world.camera_id)
        renderer.renderer.enable_segmentation_rendering()
        raw = renderer.renderer.render()
        renderer.renderer.disable_segmentation_rendering()
    names = np.array([mujoco.mj_id2name(world.model, mujoco.mjtObj.mjOBJ_GEOM, int(g)) or "" for g in range(world.model.ngeom)])
    is_geom = (raw[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)) & (raw[..., 0] >= 0)
    negative = is_geom & (np.char.find(names[np.where(is_geom, raw[..., 0], 0)], "negative") >= 0)
    assert negative.sum() > 200                                   # the negatives are in the home view …
    assert np.all(out.segmentation[negative] == -1)               # … and no fruit's pixels
    truths = ground_truth(world, out, min_pixels=30)
    assert {t.fruit_id for t in truths} <= set(world.fruit_ids)
    assert out.depth_raw is not None and out.depth_raw.max() > 5.0   # the sky lies beyond the canopy's 4 m


def test_photometric_transforms_reproducible_and_within_their_ranges():
    rng = np.random.default_rng(0)
    rgb = rng.integers(40, 220, size=(96, 128, 3), dtype=np.uint8)
    r = RandomisationRanges()
    randomiser = ImageRandomiser(r)
    a, rec_a = randomiser(rgb, None, 7)
    b, rec_b = randomiser(rgb, None, 7)
    assert np.array_equal(a, b) and rec_a == rec_b and a.shape == rgb.shape and a.dtype == np.uint8
    applied = {}
    for seed in range(60):
        out, record = randomiser(rgb, None, seed)
        for name, params in record["photometric"].items():
            applied.setdefault(name, []).append(params)
    assert r.gamma[0] / 100 <= min(p["gamma"] for p in applied["RandomGamma"])
    assert max(p["gamma"] for p in applied["RandomGamma"]) <= r.gamma[1] / 100
    assert all(r.white_balance[0] <= p["temperature"] <= r.white_balance[1] for p in applied["PlanckianJitter"])
    assert all(r.jpeg_quality[0] <= p["quality"] <= r.jpeg_quality[1] for p in applied["ImageCompression"])
    assert all(r.iso_intensity[0] <= p["intensity"] <= r.iso_intensity[1] for p in applied["ISONoise"])
    # each transform decides on its own whether it applies (not all together)
    assert 0.6 < len(applied["RandomBrightnessContrast"]) / 60 and len(applied["RandomSunFlare"]) / 60 < 0.3
    none = ImageRandomiser(RandomisationRanges.from_dict(NO_PHOTOMETRIC))
    same, record = none(rgb, None, 3)
    assert np.array_equal(same, rgb) and record["photometric"] == {}
    assert frame_seed(5, 0) == frame_seed(5, 0) != frame_seed(5, 1)


def test_background_photos_behind_the_far_background_with_feathered_edges(tmp_path):
    photo = np.zeros((300, 400, 3), np.uint8)
    photo[:] = (255, 0, 255)                                       # magenta (RGB)
    cv2.imwrite(str(tmp_path / "sky.png"), np.ascontiguousarray(photo[..., ::-1]))
    rgb = np.full((80, 100, 3), 40, np.uint8)
    depth = np.full((80, 100), 0.6, np.float32)
    depth[:, 50:] = 10.0                                           # the right half: sky
    ranges = RandomisationRanges.from_dict({**NO_PHOTOMETRIC, "background_share": 1.0, "background_gain": [1, 1],
                                            "background_feather": [1.5, 1.5]})
    out, record = ImageRandomiser(ranges, [tmp_path / "sky.png"])(rgb, depth, 4)
    assert record["background"]["file"] == "sky.png" and record["background"]["feather_px"] == 1.5
    assert np.array_equal(out[:, :40], rgb[:, :40])                # near: the render
    assert np.all(out[:, 60:] == (255, 0, 255))                    # far: the photo
    edge = out[40, 48:53, 0].astype(int)                           # feathered: a ramp, no hard step
    assert np.all(np.diff(edge) > 0) and 40 < edge[0] and edge[-1] < 255


def test_the_sim_profile_takes_the_scene_randomisation():
    from harvest_bt.drivers.sim.profile import build

    base = {"layout": None, "detector": {"type": "ground_truth"}, "policy": {"type": "demonstrator"}}
    drivers = build({**base, "randomisation": {"seed": 4, "ranges": {"wires": [3, 3]}}}, seed=7)
    try:
        world, renderer = drivers.extras["world"], drivers.extras["renderer"]
        assert world.dressing is not None and world.dressing.record["wires"] == 3
        assert renderer.image_effects is None      # the image part is render-frames', per saved frame
        assert world.dressing == draw_scene(generate_layout(7), 4, RandomisationRanges(wires=(3, 3))).dressing
    finally:
        drivers.close()
    with pytest.raises(ValueError, match="appearance or randomisation, not both"):
        build({**base, "randomisation": {"seed": 1}, "appearance": {"seed": 1}}, seed=7)
    with pytest.raises(ValueError, match="unknown range 'sky'"):
        build({**base, "randomisation": {"ranges": {"sky": 1}}}, seed=7)
