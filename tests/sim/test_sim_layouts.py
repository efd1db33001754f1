"""Layouts of the simulated canopy: determinism, geometry, reach, and the four presets' occlusion."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from harvest_bt.drivers.sim.layouts import (
    HARVEST_POINT_ELEVATION,
    PRESETS,
    Layout,
    approach_rotation,
    arm_ik,
    generate_layout,
    harvest_direction,
    harvest_point,
    list_layouts,
    point_segment_distance,
    preset,
    reachable,
)

BINS = [(0.0, 0.25), (0.25, 0.5), (0.5, 0.75), (0.75, 1.0 + 1e-9)]


def test_same_seed_gives_the_same_layout():
    a = generate_layout(7, n_fruits=6, leaf_density=0.5, cluster=0.3)
    b = generate_layout(7, n_fruits=6, leaf_density=0.5, cluster=0.3)
    assert a == b
    assert a.fruits == b.fruits and a.leaves == b.leaves and a.branches == b.branches


def test_different_seeds_differ():
    a, b = generate_layout(1), generate_layout(2)
    assert a != b
    assert a.fruits[0].centre != b.fruits[0].centre


def test_arguments_are_checked():
    with pytest.raises(ValueError, match="leaf_density"):
        generate_layout(0, leaf_density=1.5)
    with pytest.raises(ValueError, match="n_fruits"):
        generate_layout(0, n_fruits=0)
    with pytest.raises(ValueError, match="could not place 60 fruits"):
        generate_layout(0, n_fruits=60)


def _layouts():
    return [preset(n) for n in list_layouts()] + [
        generate_layout(s, n_fruits=4 + s % 5, leaf_density=(s % 4) / 3, cluster=(s % 3) / 2) for s in range(6)
    ]


@pytest.mark.parametrize("layout", _layouts(), ids=lambda L: L.name)
def test_nothing_intersects(layout: Layout):
    fruits = layout.fruits
    assert len({f.id for f in fruits}) == len(fruits)
    for i, f in enumerate(fruits):
        c = np.asarray(f.centre)
        assert 0.035 <= f.radius <= 0.04
        anchor = np.asarray(f.stem_anchor)
        assert anchor[2] > c[2] + f.radius  # the stem anchor is above the fruit
        for g in fruits[i + 1 :]:
            assert np.linalg.norm(c - np.asarray(g.centre)) > f.radius + g.radius
        for b in (*layout.branches, layout.trunk):
            assert point_segment_distance(c, b.p0, b.p1) > f.radius + b.radius
        for leaf in layout.leaves:
            pts = leaf.sample_points()
            assert np.min(np.linalg.norm(pts - c, axis=1)) > f.radius + leaf.size[2] / 2
    # In MuJoCo: no contact anywhere at rest, arm at home included.
    pytest.importorskip("mujoco")
    from harvest_bt.drivers.sim.world import SimWorld

    world = SimWorld(layout)
    assert world.data.ncon == 0


@pytest.mark.parametrize("name", list(PRESETS))
def test_every_preset_fruit_is_reachable_with_a_horizontal_approach(name):
    layout = preset(name)
    for f in layout.fruits:
        assert reachable(f.centre, f.radius, f.stem_anchor)
        c = np.asarray(f.centre)
        u = -harvest_direction(c)
        R = approach_rotation(u)
        for p in (c, harvest_point(c, f.radius, f.stem_anchor)):
            q = arm_ik(p, R)
            assert q is not None
    if name == "sparse":  # the closed-form IK lands where MuJoCo says it does
        pytest.importorskip("mujoco")
        from harvest_bt.drivers.sim.world import SimWorld

        world = SimWorld(layout)
        for f in layout.fruits:
            c = np.asarray(f.centre)
            R = approach_rotation(-harvest_direction(c))
            world.set_arm_q(arm_ik(c, R))
            T = world.tcp_pose()
            assert np.allclose(T[:3, 3], c, atol=1e-6) and np.allclose(T[:3, :3], R, atol=1e-6)


def test_harvest_point_rule():
    c = np.array([0.7, 0.2, 0.5])
    r = 0.04
    hp = harvest_point(c, r, c + [0.0, 0.0, 0.07])
    assert np.linalg.norm(hp - c) == pytest.approx(r)
    assert hp[2] == pytest.approx(c[2] - r * math.sin(HARVEST_POINT_ELEVATION))
    horiz = (hp - c)[:2] / np.linalg.norm((hp - c)[:2])
    assert np.allclose(horiz, -c[:2] / np.linalg.norm(c[:2]))  # faces the base axis


def test_unknown_preset_is_a_clear_error():
    with pytest.raises(ValueError) as err:
        preset("jungle")
    msg = str(err.value)
    assert "jungle" in msg
    for name in list_layouts():
        assert name in msg


def test_preset_variants_are_reproducible_layouts_of_the_same_kind():
    from harvest_bt.drivers.sim.layouts import PRESET_PARAMS, preset_variant, variant_seed
    from harvest_bt.learning.collection.collect import episode_seed

    assert preset_variant("dense", 0) is preset("dense")
    demo_seeds = {episode_seed(s, i) for s in range(3) for i in range(300)}
    for name, params in PRESET_PARAMS.items():
        a, b = preset_variant(name, 1), preset_variant(name, 2)
        assert a.name == f"{name}~1" and len(a.fruits) == len(preset(name).fruits) == params["n_fruits"]
        assert a == preset_variant(name, 1)                      # same variant, same layout
        assert a.fruits != b.fruits != preset(name).fruits       # another variant, other fruit
        assert a.seed not in {p["seed"] for p in PRESET_PARAMS.values()} | demo_seeds
        assert a.seed in {variant_seed(name, 1, r) for r in range(100)}
    with pytest.raises(ValueError, match="variant must be"):
        preset_variant("sparse", -1)
    with pytest.raises(ValueError, match="unknown layout preset"):
        preset_variant("jungle", 1)


def test_the_sim_profile_takes_a_variant_of_a_preset_only():
    from harvest_bt.drivers.sim.layouts import preset_variant
    from harvest_bt.drivers.sim.profile import select_layout

    assert select_layout({"layout": "dense", "layout_variant": 2}, seed=5) == preset_variant("dense", 2)
    assert select_layout({"layout_variant": 0}, seed=5) == select_layout({}, seed=5)  # generated from the seed
    with pytest.raises(ValueError, match="layout_variant 3 needs a preset layout") as err:
        select_layout({"layout_variant": 3}, seed=5)
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="integer ≥ 0"):
        select_layout({"layout": "dense", "layout_variant": "two"}, seed=5)


def test_the_sim_profile_generates_a_layout_with_the_given_arguments():
    from harvest_bt.drivers.sim.profile import select_layout

    params = {"n_fruits": 7, "leaf_density": 0.8, "cluster": 0.6}
    assert select_layout({"layout_params": params}, seed=5) == generate_layout(5, **params)
    assert len(select_layout({"layout_params": {"n_fruits": 4}}, seed=5).fruits) == 4
    for bad, message in (({"n_fruit": 7}, r"unknown layout_params \['n_fruit'\]"),
                         ({"n_fruits": 6.5}, "n_fruits must be an integer, got 6.5"),
                         ({"leaf_density": "dense"}, "leaf_density must be a number, got 'dense'"),
                         ({"leaf_density": 1.5}, r"leaf_density must lie in \[0, 1\]"),
                         ([7], "must be a mapping")):
        with pytest.raises(ValueError, match=message) as err:
            select_layout({"layout_params": bad}, seed=5)
        assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="layout_params .* is for generated layouts; layout 'dense' is a preset"):
        select_layout({"layout": "dense", "layout_params": params}, seed=5)


def test_mixed_canopies_span_the_evaluation_layouts():
    from harvest_bt.drivers.sim.layouts import MIXED_CANOPY, PRESET_PARAMS, mixed_canopy_params

    drawn = [mixed_canopy_params(seed) for seed in range(400)]
    assert mixed_canopy_params(17) == mixed_canopy_params(17) and drawn[0] != drawn[1]
    counts = {n: sum(p["n_fruits"] == n for p in drawn) for n in (5, 6, 7)}
    assert all(60 < c < 200 for c in counts.values()), counts
    density = np.array([p["leaf_density"] for p in drawn])
    assert density.min() >= MIXED_CANOPY["leaf_density"][0] and density.max() <= MIXED_CANOPY["leaf_density"][1]
    clustered = [p for p in drawn if p["cluster"] > 0]
    assert 60 < len(clustered) < 140 and all(0.5 <= p["cluster"] <= 0.9 for p in clustered)
    # every evaluation layout's arguments lie inside the range (its canopies are seen in training)
    for name in PRESETS:
        preset = PRESET_PARAMS[name]
        assert MIXED_CANOPY["n_fruits"][0] <= preset["n_fruits"] <= MIXED_CANOPY["n_fruits"][1]
        assert MIXED_CANOPY["leaf_density"][0] <= preset["leaf_density"] <= MIXED_CANOPY["leaf_density"][1]
        assert preset.get("cluster", 0.0) == 0.0 or MIXED_CANOPY["cluster"][0] <= preset["cluster"] <= MIXED_CANOPY["cluster"][1]
    assert sum(p["leaf_density"] > 0.75 for p in drawn) > 40  # dense canopies too, not only the default 0.35


def test_presets_are_listed_and_documented():
    from harvest_bt.drivers.sim.layouts import NAMED_LAYOUTS

    names = list_layouts()
    assert names == ["sparse", "moderate", "dense", "clustered",
                     "occlusion-0", "occlusion-1", "occlusion-2", "occlusion-3"]
    assert list(PRESETS) == names[:4]
    for name in names:
        layout = preset(name)
        assert layout.name == name
        assert layout.description and NAMED_LAYOUTS[name].__doc__
        assert preset(name) is layout  # built once
    assert sum(len(preset(n).fruits) for n in PRESETS) == 25  # the paper's 25 cases


def test_front_leaves_fixes_every_fruits_leaf_count():
    from harvest_bt.drivers.sim.layouts import PRESET_PARAMS

    with pytest.raises(ValueError, match="front_leaves must be"):
        generate_layout(0, front_leaves=5)
    bare = generate_layout(3, n_fruits=5, leaf_density=0.0, front_leaves=0)
    light = generate_layout(3, n_fruits=5, leaf_density=0.0, front_leaves=1)
    heavy = generate_layout(3, n_fruits=5, leaf_density=0.0, front_leaves=4)
    assert bare.fruits == light.fruits == heavy.fruits  # the leaves come after the fruits
    # leaf_density 0: round(2 + 0) decorative leaves plus one per branch, then k per fruit
    assert len(light.leaves) - len(bare.leaves) == 5 and len(heavy.leaves) - len(bare.leaves) == 20
    levels = [PRESET_PARAMS[f"occlusion-{k}"]["front_leaves"] for k in range(4)]
    assert levels == sorted(levels) and levels[0] == 0


@pytest.fixture(scope="module")
def preset_truth():
    """φ and harvest-point visibility of every preset fruit, rendered from HOME_Q."""
    pytest.importorskip("mujoco")
    os.environ.setdefault("MUJOCO_GL", "egl")
    from harvest_bt.drivers.sim.groundtruth import ground_truth
    from harvest_bt.drivers.sim.render import SimRenderer
    from harvest_bt.drivers.sim.world import HOME_Q, SimWorld

    out = {}
    for name in list_layouts():
        world = SimWorld(preset(name))
        assert np.allclose(world.arm_q(), HOME_Q)
        with SimRenderer(world) as r:
            frame = r.render()
        out[name] = ground_truth(world, frame)
        assert len(out[name]) == len(world.fruit_ids), f"{name}: every fruit is visible from home"
    return out


def test_presets_span_all_four_occlusion_bins(preset_truth):
    phis = [t.phi for truths in preset_truth.values() for t in truths]
    counts = [sum(lo <= p < hi for p in phis) for lo, hi in BINS]
    assert all(n >= 2 for n in counts), f"φ per bin {counts}: {sorted(round(p, 2) for p in phis)}"
    sparse = [t.phi for t in preset_truth["sparse"]]
    dense = [t.phi for t in preset_truth["dense"]]
    assert np.median(sparse) < 0.25 and np.median(dense) >= 0.5


def test_most_harvest_points_are_visible_from_the_robot(preset_truth):
    flags = [t.harvest_point_visible for truths in preset_truth.values() for t in truths]
    assert np.mean(flags) >= 0.75
    assert all(t.harvest_point_visible for t in preset_truth["sparse"])
