"""The layout generator: determinism, argument checks, geometry, reach, front leaves; the canopy distributions."""

from __future__ import annotations

import numpy as np
import pytest

from harvest_bt.drivers.sim.canopies import MIXED_CANOPY, OCCLUDED_CANOPY, canopy_params, mixed_canopy_params
from harvest_bt.drivers.sim.generator import generate_layout, reachable
from harvest_bt.drivers.sim.groundtruth import annotated_harvest_point
from harvest_bt.drivers.sim.layout import Layout, point_segment_distance
from harvest_bt.drivers.sim.presets import PRESET_PARAMS, PRESETS, list_layouts, preset
from harvest_bt.method.approach import approach_axis, grasp_orientation
from harvest_bt.motion.closed_form import arm_ik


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
        u = approach_axis(c)
        R = grasp_orientation(u)
        for p in (c, annotated_harvest_point(c, f.radius, f.stem_anchor)):
            q = arm_ik(p, R)
            assert q is not None
    if name == "sparse":  # the closed-form IK lands where MuJoCo says it does
        pytest.importorskip("mujoco")
        from harvest_bt.drivers.sim.world import SimWorld

        world = SimWorld(layout)
        for f in layout.fruits:
            c = np.asarray(f.centre)
            R = grasp_orientation(approach_axis(c))
            world.set_arm_q(arm_ik(c, R))
            T = world.tcp_pose()
            assert np.allclose(T[:3, 3], c, atol=1e-6) and np.allclose(T[:3, :3], R, atol=1e-6)


def test_front_leaves_fixes_every_fruits_leaf_count():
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


def test_occluded_canopies_put_every_fruit_behind_two_to_four_leaves():
    drawn = [canopy_params("occluded", seed) for seed in range(400)]
    assert canopy_params("occluded", 17) == canopy_params("occluded", 17) and drawn[:5] != drawn[5:10]
    levels = {k: sum(p["front_leaves"] == k for p in drawn) for k in (2, 3, 4)}
    assert sum(levels.values()) == 400 and levels[4] > levels[3] > 60 and levels[2] > 60, levels
    assert all(5 <= p["n_fruits"] <= 7 and 0.6 <= p["leaf_density"] <= 1.0 and "cluster" not in p for p in drawn)
    assert set(OCCLUDED_CANOPY["front_leaves"]) == {2, 3, 4}
    # the drawn arguments build layouts, every fruit behind that many front leaves
    for seed in range(3):
        params = canopy_params("occluded", seed)
        layout = generate_layout(seed, **params)
        bare = generate_layout(seed, **{**params, "front_leaves": 0})
        assert layout.fruits == bare.fruits and len(layout.fruits) == params["n_fruits"]
        placed, asked = len(layout.leaves) - len(bare.leaves), params["front_leaves"] * len(layout.fruits)
        assert asked - 2 <= placed <= asked  # a leaf with no room left is not placed


def test_canopy_choices():
    assert canopy_params("fixed", 3) is None
    assert canopy_params("mixed", 3) == mixed_canopy_params(3)
    with pytest.raises(ValueError, match="layouts must be one of mixed, occluded, fixed, got 'jungle'"):
        canopy_params("jungle", 3)
