"""Canopy distributions: the generator arguments each demonstration canopy is drawn with.

A collection (``harvest-bt collect --layouts NAME``) draws every try's canopy from one named
distribution by the try's seed (same seed → same arguments → same layout, so a collection resumes
and repeats exactly). Without one, every generated layout has
:func:`~.generator.generate_layout`'s defaults (6 fruits, leaf density 0.35, no clusters), and a
policy never sees dense, clustered or heavily occluded foliage before it is evaluated on it.

- ``mixed`` (:data:`MIXED_CANOPY`): the range the four evaluation layouts span — 5 to 7 fruits,
  sparse (leaf density 0.1) to dense (0.85) foliage, a quarter of the canopies clustered (fruit
  behind fruit, like ``clustered``'s 0.8).
- ``occluded`` (:data:`OCCLUDED_CANOPY`): the occlusion experiment's kind of canopy at its hard end —
  every fruit behind exactly 2, 3 or 4 front leaves (φ ≈ 0.5–1 in the home view; 4 leaves leave a
  small window), dense decorative foliage, no clusters. Its layouts come from the tries' own seeds,
  never from the salted seeds of the occlusion experiment's variants (:func:`~.presets.variant_seed`).
"""

from __future__ import annotations

from typing import Any

MIXED_CANOPY: dict[str, Any] = {"n_fruits": (5, 7), "leaf_density": (0.05, 0.9), "clustered_share": 0.25,
                                "cluster": (0.5, 0.9)}

#: ``front_leaves`` is drawn from its values with the given weights (half the canopies behind 4 leaves:
#: the heavily occluded bin, φ ≥ 0.75, is what a policy trained on ``mixed`` canopies sees least).
OCCLUDED_CANOPY: dict[str, Any] = {"n_fruits": (5, 7), "leaf_density": (0.6, 1.0),
                                   "front_leaves": {2: 0.25, 3: 0.25, 4: 0.5}}

#: The named distributions, with what ``collect`` records in a dataset's identity for each.
CANOPIES: dict[str, dict[str, Any]] = {"mixed": MIXED_CANOPY, "occluded": OCCLUDED_CANOPY}

#: ``layouts`` values a collection accepts: a named distribution, or ``fixed`` (the generator's defaults).
LAYOUT_CHOICES: tuple[str, ...] = (*CANOPIES, "fixed")


def mixed_canopy_params(seed: int) -> dict[str, Any]:
    """Generator arguments for one canopy drawn from :data:`MIXED_CANOPY` by ``seed``."""
    import numpy as np  # on use: the CLI reads LAYOUT_CHOICES when it starts, before numpy is needed

    rng = np.random.default_rng([int(seed), 0xCA40])
    low, high = MIXED_CANOPY["n_fruits"]
    clustered = bool(rng.random() < MIXED_CANOPY["clustered_share"])
    return {"n_fruits": int(rng.integers(low, high + 1)),
            "leaf_density": round(float(rng.uniform(*MIXED_CANOPY["leaf_density"])), 3),
            "cluster": round(float(rng.uniform(*MIXED_CANOPY["cluster"])), 3) if clustered else 0.0}


def occluded_canopy_params(seed: int) -> dict[str, Any]:
    """Generator arguments for one canopy drawn from :data:`OCCLUDED_CANOPY` by ``seed``."""
    import numpy as np

    rng = np.random.default_rng([int(seed), 0x0CC1])
    low, high = OCCLUDED_CANOPY["n_fruits"]
    levels = list(OCCLUDED_CANOPY["front_leaves"])
    weights = np.array([OCCLUDED_CANOPY["front_leaves"][k] for k in levels], dtype=float)
    return {"n_fruits": int(rng.integers(low, high + 1)),
            "leaf_density": round(float(rng.uniform(*OCCLUDED_CANOPY["leaf_density"])), 3),
            "front_leaves": int(rng.choice(levels, p=weights / weights.sum()))}


_DRAWS = {"mixed": mixed_canopy_params, "occluded": occluded_canopy_params}


def check_layouts(layouts: str) -> str:
    """``layouts`` when it is one of :data:`LAYOUT_CHOICES`; else a one-line ValueError naming it."""
    if layouts not in LAYOUT_CHOICES:
        raise ValueError(f"layouts must be one of {', '.join(LAYOUT_CHOICES)}, got {layouts!r}")
    return layouts


def canopy_params(layouts: str, seed: int) -> dict[str, Any] | None:
    """The generator arguments of the try seeded ``seed`` under ``layouts`` (one of
    :data:`LAYOUT_CHOICES`); None for ``fixed``. ValueError naming the value for anything else."""
    if check_layouts(layouts) == "fixed":
        return None
    return _DRAWS[layouts](seed)
