"""The named layouts: the paper's four evaluation layouts, the occlusion experiment's, and their variants.

The four presets (:data:`PRESETS`: ``sparse``, ``moderate``, ``dense``, ``clustered``) hold
5 + 6 + 7 + 7 = 25 fruits, one per harvesting case of the paper's protocol; the occlusion layouts
(:data:`OCCLUSION_LAYOUTS`) put exactly k front leaves before every fruit. Each is a seeded
:func:`~.generator.generate_layout` (:data:`PRESET_PARAMS`), built once; :func:`preset_variant`
gives other layouts of the same kind from salted seeds.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache
from typing import Any

import numpy as np

from .generator import generate_layout
from .layout import Layout


#: The generator arguments of the named layouts (the paper's 4 evaluation layouts, then the occlusion
#: experiment's).
PRESET_PARAMS: dict[str, dict[str, Any]] = {
    "sparse": {"seed": 11, "n_fruits": 5, "leaf_density": 0.1},
    "moderate": {"seed": 23, "n_fruits": 6, "leaf_density": 0.4},
    "dense": {"seed": 37, "n_fruits": 7, "leaf_density": 0.85},
    "clustered": {"seed": 41, "n_fruits": 7, "leaf_density": 0.25, "cluster": 0.8},
    # the occlusion experiment (Table II by level): every fruit behind exactly k front leaves
    "occlusion-0": {"seed": 53, "n_fruits": 6, "leaf_density": 0.0, "front_leaves": 0},
    "occlusion-1": {"seed": 59, "n_fruits": 6, "leaf_density": 1 / 3, "front_leaves": 1},
    "occlusion-2": {"seed": 61, "n_fruits": 6, "leaf_density": 2 / 3, "front_leaves": 2},
    "occlusion-3": {"seed": 67, "n_fruits": 6, "leaf_density": 1.0, "front_leaves": 4},
}


def _preset_layout(name: str) -> Layout:
    return generate_layout(name=name, **PRESET_PARAMS[name])


def sparse() -> Layout:
    """``sparse``: 5 oranges hanging free on separate branches, few leaves (seed 11, leaf_density 0.1).

    The easy end of Table II: from the home view four fruits have φ = 0 and one a leaf over its edge
    (φ ≈ 0.4); every harvest point is visible.
    """
    return _preset_layout("sparse")


def moderate() -> Layout:
    """``moderate``: 6 oranges on separate branches, one or two leaves in front of most of them
    (seed 23, leaf_density 0.4): φ from the home view ≈ 0.23, 0.26, 0.30, 0.56, 0.68, 0.90 — every
    occlusion level once or twice; every harvest point visible.
    """
    return _preset_layout("moderate")


def dense() -> Layout:
    """``dense``: 7 oranges deep in the foliage (seed 37, leaf_density 0.85): two or three leaves in
    front of most fruits, φ ≈ 0.64 for one and 0.8–1.0 for the others, some seen only through a
    window between leaves (visible fraction down to a few %, harvest point hidden for two).
    """
    return _preset_layout("dense")


def clustered() -> Layout:
    """``clustered``: 7 oranges in clusters of two or three along shared branches (seed 41, cluster
    0.8, leaf_density 0.25): the rear fruit of a cluster is partly hidden by the one in front, whose
    outline in turn borders its neighbours; φ ≈ 0.24–0.68 with one rear fruit at φ ≈ 1 (9 % visible).
    Least-occluded-first matters: reaching a rear fruit first plows through the front ones.
    """
    return _preset_layout("clustered")


#: The four named layouts (the paper's 4 evaluation layouts): name → a function building it.
PRESETS: dict[str, Callable[[], Layout]] = {"sparse": sparse, "moderate": moderate, "dense": dense,
                                             "clustered": clustered}


#: What k front leaves per fruit give (ground-truth φ of the whole outline from the home view; the
#: pipeline's φ of eq. 7, on the detector's mask and the depth image, reads lower).
FRONT_LEAVES_GIVE = ("φ ≈ 0", "φ ≈ 0.25–0.5", "φ ≈ 0.5–0.75", "φ ≈ 0.75–1, the fruit seen through a window",
                     "φ ≈ 0.75–1 with a third or less of the fruit visible through a small window")


def _occlusion_layout(level: int) -> Callable[[], Layout]:
    name = f"occlusion-{level}"
    params = PRESET_PARAMS[name]
    leaves = params["front_leaves"]

    def build() -> Layout:
        return _preset_layout(name)

    build.__name__ = name.replace("-", "_")
    build.__doc__ = (f"``{name}``: 6 oranges on separate branches, every one behind exactly {leaves} front "
                     f"{'leaf' if leaves == 1 else 'leaves'} (seed {params['seed']}): "
                     f"{FRONT_LEAVES_GIVE[leaves]} from the home view. Level {level} of the occlusion "
                     "experiment (Table II with every level populated: ``harvest-bt eval --layouts "
                     "occlusion``), not one of the paper's protocol layouts.")
    return build


#: The occlusion experiment's layouts, light to heavy: name → a function building it (0, 1, 2 and 4
#: front leaves per fruit: with 3, the pipeline's φ at selection stays below 0.75 for most fruits).
OCCLUSION_LAYOUTS: dict[str, Callable[[], Layout]] = {f"occlusion-{k}": _occlusion_layout(k) for k in range(4)}

#: Every named layout: the protocol's presets, then the occlusion experiment's.
NAMED_LAYOUTS: dict[str, Callable[[], Layout]] = {**PRESETS, **OCCLUSION_LAYOUTS}

#: salt of the variant seeds (:func:`variant_seed`), so they are not the demonstrations' seeds
_VARIANT_SALT = 0x5EED_7A21


def variant_seed(name: str, variant: int, retry: int = 0) -> int:
    """The generator seed of variant ``variant`` ≥ 1 of preset ``name`` (``retry``: the next one when a
    seed's fruits do not fit). Derived from the preset's seed through a salted ``SeedSequence``, never
    one of the four presets' seeds."""
    base = PRESET_PARAMS[name]["seed"]
    preset_seeds = {p["seed"] for p in PRESET_PARAMS.values()}
    k = 0
    while True:
        words = [int(base), int(variant), int(retry), _VARIANT_SALT] + ([k] if k else [])
        seed = int(np.random.SeedSequence(words).generate_state(1, dtype=np.uint32)[0] % (2**31 - 16))
        if seed not in preset_seeds:
            return seed
        k += 1


def preset_variant(name: str, variant: int = 0) -> Layout:
    """Preset ``name`` (``variant`` 0) or another layout of the same kind: the preset's generator
    arguments (fruit count, leaf density, clustering) with :func:`variant_seed` — same arguments, same
    layout. Named ``"<name>~<variant>"``. ValueError for an unknown name or a negative variant."""
    if name not in NAMED_LAYOUTS:
        raise ValueError(f"unknown layout preset {name!r}; presets: {', '.join(NAMED_LAYOUTS)}")
    variant = int(variant)
    if variant < 0:
        raise ValueError(f"layout variant must be ≥ 0, got {variant}")
    if variant == 0:
        return preset(name)
    params = {k: v for k, v in PRESET_PARAMS[name].items() if k != "seed"}
    for retry in range(100):
        try:
            return generate_layout(variant_seed(name, variant, retry), name=f"{name}~{variant}", **params)
        except ValueError:  # the fruits did not fit with this seed: the next derived one
            continue
    raise ValueError(f"no {name} layout variant {variant} fits after 100 seeds")  # pragma: no cover


def list_layouts() -> list[str]:
    """The named layouts: the protocol's presets (:data:`PRESETS`), then the occlusion experiment's."""
    return list(NAMED_LAYOUTS)


@lru_cache(maxsize=None)
def _preset_cached(name: str) -> Layout:
    layout = NAMED_LAYOUTS[name]()
    return Layout(layout.name, layout.seed, layout.fruits, layout.leaves, layout.branches, layout.trunk,
                  description=(NAMED_LAYOUTS[name].__doc__ or "").strip())


def preset(name: str) -> Layout:
    """The named layout; ValueError naming them all for an unknown name."""
    if name not in NAMED_LAYOUTS:
        raise ValueError(f"unknown layout preset {name!r}; presets: {', '.join(NAMED_LAYOUTS)}")
    return _preset_cached(name)
