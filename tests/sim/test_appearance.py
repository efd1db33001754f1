"""Domain randomisation of the canopy's looks: seeded, within its ranges, the default look inside
them, resized fruits still hanging from their stems, ellipsoidal fruits annotated on their surface."""

from __future__ import annotations

import colorsys

import numpy as np
import pytest

from harvest_bt.drivers.sim.appearance import (AppearanceRanges, ImageEffects, appearance_from_config,
                                               draw_appearance, randomised_layout)
from harvest_bt.drivers.sim.assembly import FRUIT_RGBA, _leaf_rgba
from harvest_bt.drivers.sim.generator import generate_layout
from harvest_bt.drivers.sim.groundtruth import annotated_harvest_point, surface_normal


@pytest.fixture(scope="module")
def layout():
    return generate_layout(7)


def _hsv(rgba):
    return colorsys.rgb_to_hsv(*rgba[:3])


def test_same_seed_same_look_other_seed_other_look(layout):
    a, b, c = draw_appearance(layout, 3), draw_appearance(layout, 3), draw_appearance(layout, 4)
    assert a == b and a != c
    assert set(a.fruit_rgba) == {f.id for f in layout.fruits} and len(a.leaf_rgba) == len(layout.leaves)


def test_draws_stay_in_their_ranges(layout):
    r = AppearanceRanges()
    for seed in range(20):
        look = draw_appearance(layout, seed, r)
        for f in layout.fruits:
            h, s, v = _hsv(look.fruit_rgba[f.id])
            assert r.fruit_hue[0] - r.fruit_hue_spread - 1e-9 <= h <= r.fruit_hue[1] + r.fruit_hue_spread + 1e-9
            assert r.fruit_elongation[0] <= look.fruit_elongation[f.id] <= r.fruit_elongation[1]
            low = r.fruit_scale[0] * (1 - r.fruit_scale_spread)
            assert low - 1e-9 <= look.fruit_scale[f.id] <= r.fruit_scale[1] * (1 + r.fruit_scale_spread) + 1e-9
        elevation = np.degrees(np.arcsin(-look.sun_dir[2] / np.linalg.norm(look.sun_dir)))
        assert r.sun_elevation[0] - 1e-6 <= elevation <= r.sun_elevation[1] + 1e-6


def test_the_default_look_is_inside_the_ranges():
    r = AppearanceRanges()
    h, s, v = _hsv(FRUIT_RGBA)
    assert r.fruit_hue[0] <= h <= r.fruit_hue[1] and r.fruit_saturation[0] <= s <= r.fruit_saturation[1]
    for i in range(5):
        h, s, v = _hsv(_leaf_rgba(i))
        assert r.leaf_hue[0] <= h <= r.leaf_hue[1] and r.leaf_value[0] - r.leaf_value_spread <= v <= r.leaf_value[1] + r.leaf_value_spread
    assert r.sun_diffuse[0] <= 0.55 <= r.sun_diffuse[1] and r.headlight_ambient[0] <= 0.35 <= r.headlight_ambient[1]
    assert r.exposure[0] <= 1.0 <= r.exposure[1] and r.blur_sigma[0] == 0.0 and r.noise_sigma[0] == 0.0


def test_resized_fruits_keep_their_stem_anchor(layout):
    look = draw_appearance(layout, 5)
    resized = randomised_layout(layout, look)
    for before, after in zip(layout.fruits, resized.fruits):
        assert after.radius == pytest.approx(before.radius * look.fruit_scale[before.id])
        assert after.stem_anchor == before.stem_anchor
        gap = lambda f: np.linalg.norm(np.subtract(f.stem_anchor, f.centre)) - f.radius
        assert gap(after) == pytest.approx(gap(before))
    for i, (before, after) in enumerate(zip(layout.leaves, resized.leaves)):
        assert after.size[0] == pytest.approx(before.size[0] * look.leaf_scale[i]) and after.size[2] == before.size[2]


def test_an_ellipsoidal_fruits_harvest_point_is_on_its_surface():
    centre, anchor, r = np.array([0.6, 0.1, 0.5]), np.array([0.6, 0.1, 0.6]), 0.04
    axes = np.array([r, r, 1.1 * r])
    R = np.eye(3)
    p = annotated_harvest_point(centre, r, anchor, body=(axes, R))
    d = (p - centre) / axes
    assert float(d @ d) == pytest.approx(1.0)
    sphere = annotated_harvest_point(centre, r, anchor)
    assert np.linalg.norm(sphere - centre) == pytest.approx(r)
    # same direction from the centre, another distance
    assert np.allclose((p - centre) / np.linalg.norm(p - centre), (sphere - centre) / r)
    n = surface_normal(p, centre, (axes, R))
    assert np.linalg.norm(n) == pytest.approx(1.0) and n @ (p - centre) > 0
    assert np.array_equal(annotated_harvest_point(centre, r, anchor, body=(np.full(3, r), R)), sphere)


def test_image_effects_are_seeded_and_keep_the_frame_shape():
    rgb = np.random.default_rng(0).integers(0, 256, (48, 64, 3), dtype=np.uint8)
    a, b = ImageEffects(seed=2), ImageEffects(seed=2)
    out = a(rgb)
    assert out.shape == rgb.shape and out.dtype == np.uint8 and np.array_equal(out, b(rgb))
    assert not np.array_equal(a(rgb), out)  # each call draws its own effects
    flat = ImageEffects(AppearanceRanges(exposure=(1.0, 1.0), white_balance=0.0, blur_sigma=(0.0, 0.0),
                                         noise_sigma=(0.0, 0.0)))
    assert np.abs(flat(rgb).astype(int) - rgb).max() <= 1


def test_profile_entry_errors_name_the_value(layout):
    look, effects = appearance_from_config({"seed": 4, "fruit_hue": [0.05, 0.08]}, layout, 0)
    assert all(0.03 <= _hsv(c)[0] <= 0.1 for c in look.fruit_rgba.values())
    assert appearance_from_config({}, layout, 9)[0] == draw_appearance(layout, 9)  # no seed: the run's
    for bad, message in [([1], "must be a mapping"), ({"seed": -1}, "seed must be an integer"),
                         ({"fruit_hue": [0.3, 0.1]}, "low ≤ high"), ({"fruit_hue": [0.1, float("nan")]}, "low ≤ high"),
                         ({"fruit_colour": [0, 1]}, "unknown range 'fruit_colour'"), ({"light_tint": -1}, "≥ 0")]:
        with pytest.raises(ValueError, match=message):
            appearance_from_config(bad, layout, 0)


def test_a_randomised_sim_profile_renders_and_annotates(tmp_path):
    from harvest_bt.drivers.sim.groundtruth import ground_truth
    from harvest_bt.drivers.sim.profile import build

    drivers = build({"layout": None, "appearance": {"seed": 1}, "detector": {"type": "ground_truth"},
                     "policy": {"type": "demonstrator"}}, seed=7)
    try:
        world, renderer = drivers.extras["world"], drivers.extras["renderer"]
        assert world.appearance is not None and renderer.image_effects is not None
        out = renderer.render()
        truths = ground_truth(world, out)
        assert truths and all(t.visible_mask.any() for t in truths)
        default = build({"layout": None, "detector": {"type": "ground_truth"}, "policy": {"type": "demonstrator"}}, seed=7)
        try:
            assert not np.array_equal(default.extras["renderer"].render().rgb, out.rgb)
        finally:
            default.close()
    finally:
        drivers.close()


def test_the_referee_finds_the_scheduled_fruit_without_an_id():
    """A learned detector knows no fruit ids: the referee takes the fruit at the selected point."""
    from harvest_bt.drivers.sim.groundtruth import annotated_harvest_point
    from harvest_bt.drivers.sim.profile import build

    drivers = build({"layout": "sparse", "detector": {"type": "ground_truth"}, "policy": {"type": "demonstrator"}})
    try:
        world, referee = drivers.extras["world"], drivers.referee
        for fid in world.fruit_ids:
            P = annotated_harvest_point(world.fruit_centre(fid), world.fruit_radius(fid), world.fruit_stem_anchor(fid))
            referee.begin_attempt(None, P + np.array([0.0, 0.0, 0.01]))
            assert referee.target == fid
        referee.begin_attempt(None, np.array([0.3, 0.0, 1.0]))   # nothing there
        assert referee.target is None and referee.judge("failure", "budget exceeded")["fruit_id"] is None
        referee.begin_attempt(3, None)
        assert referee.target == 3
    finally:
        drivers.close()
