"""The named layouts: the four presets and the occlusion layouts, their variants, and their occlusion."""

from __future__ import annotations

import numpy as np
import pytest

from harvest_bt.drivers.sim.presets import (
    NAMED_LAYOUTS,
    PRESET_PARAMS,
    PRESETS,
    list_layouts,
    preset,
    preset_variant,
    variant_seed,
)

BINS = [(0.0, 0.25), (0.25, 0.5), (0.5, 0.75), (0.75, 1.0 + 1e-9)]


def test_unknown_preset_is_a_clear_error():
    with pytest.raises(ValueError) as err:
        preset("jungle")
    msg = str(err.value)
    assert "jungle" in msg
    for name in list_layouts():
        assert name in msg


def test_preset_variants_are_reproducible_layouts_of_the_same_kind():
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
    from harvest_bt.drivers.sim.profile import select_layout

    assert select_layout({"layout": "dense", "layout_variant": 2}, seed=5) == preset_variant("dense", 2)
    assert select_layout({"layout_variant": 0}, seed=5) == select_layout({}, seed=5)  # generated from the seed
    with pytest.raises(ValueError, match="layout_variant 3 needs a preset layout") as err:
        select_layout({"layout_variant": 3}, seed=5)
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="integer ≥ 0"):
        select_layout({"layout": "dense", "layout_variant": "two"}, seed=5)


def test_presets_are_listed_and_documented():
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


@pytest.fixture(scope="module")
def preset_truth():
    """φ and harvest-point visibility of every preset fruit, rendered from the home configuration."""
    pytest.importorskip("mujoco")
    from harvest_bt.drivers.sim.groundtruth import ground_truth
    from harvest_bt.drivers.sim.render import SimRenderer
    from harvest_bt.drivers.sim.home import home_q
    from harvest_bt.drivers.sim.world import SimWorld

    out = {}
    for name in list_layouts():
        world = SimWorld(preset(name))
        assert np.allclose(world.arm_q(), home_q())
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

