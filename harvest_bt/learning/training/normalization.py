"""How the processors normalise each feature, and the statistics they are made with.

LeRobot pitfalls handled here (docs/design.md §10):

- ACT's default ``normalization_mapping`` has no ``ENV`` entry, which would leave e_t un-normalised:
  :data:`NORMALIZATION_MAPPING_NAMES` sets every type explicitly (MEAN_STD, ``ENV`` included).
- A feature that is constant in the demonstrations (e_t's validity flag v is 1 in every recorded frame
  when the target is never lost) has a std of ~0 (exactly 0, or ~3e-4·|x| from LeRobot's float32
  sqrt(E[x²] − E[x]²)), and LeRobot normalises as (x − mean)/(std + 1e-8): a v = 0 at run time would
  become −1e8. :func:`safe_stats` sets the std of components whose min equals their max to 1 (centred,
  not scaled) before the processors are made, so the saved processors carry it. For MIN_MAX features
  (the diffusion baseline's state and action) it widens such a component's [min, max] to
  [c − 1, c + 1], which maps c to 0 with unit scale instead of dividing by 1e-8.
"""

from __future__ import annotations

import logging
from collections.abc import Collection
from typing import Any

import numpy as np

from harvest_bt.policy.features import ACTION_KEY

log = logging.getLogger(__name__)

#: Every feature type normalised explicitly; ACT's default mapping lacks "ENV" (docs/design.md §10).
NORMALIZATION_MAPPING_NAMES = {"VISUAL": "MEAN_STD", "STATE": "MEAN_STD", "ENV": "MEAN_STD",
                               "ACTION": "MEAN_STD"}


def normalization_mapping(names: dict[str, str] | None = None) -> dict[str, Any]:
    """LeRobot's ``normalization_mapping`` (feature type → ``NormalizationMode``) of ``names``
    (default :data:`NORMALIZATION_MAPPING_NAMES`)."""
    from lerobot.configs.types import NormalizationMode

    return {k: NormalizationMode(v) for k, v in (names or NORMALIZATION_MAPPING_NAMES).items()}


def safe_stats(stats: dict[str, dict[str, Any]], keys: Collection[str], min_std: float = 1e-6,
               min_max_keys: Collection[str] = ()) -> dict[str, dict[str, Any]]:
    """A copy of the dataset stats where a feature component that is constant in the data has std 1,
    so the normaliser centres it instead of dividing run-time deviations by ~0 (see the module doc).

    Constant means max − min ≤ ``min_std`` · max(1, |mean|) (from the exact min/max stats). LeRobot's
    std of a constant is not 0 in general: it is computed as sqrt(E[x²] − E[x]²) in float32, so a
    constant 0.9 comes out as 3.5e-4 and a run-time 0.5 would normalise to −1000.
    For ``min_max_keys`` (MIN_MAX-normalised features) the [min, max] of a constant component c is
    widened to [c − 1, c + 1] as well (c ↦ 0, unit scale).
    """
    out = {}
    for key, st in stats.items():
        st = dict(st)
        if key in keys and "std" in st:
            std = np.asarray(st["std"], dtype=np.float64)
            if "min" in st and "max" in st:
                spread = np.asarray(st["max"], np.float64) - np.asarray(st["min"], np.float64)
                scale = np.maximum(1.0, np.abs(np.asarray(st.get("mean", 0.0), np.float64)))
                constant = spread <= min_std * scale
            else:
                constant = std < min_std
            if np.any(constant):
                log.info("%s: %d component(s) constant in the data, normalised by 1 there",
                         key, int(np.sum(constant)))
            st["std"] = np.where(constant, 1.0, std)
            if key in min_max_keys and "min" in st and "max" in st and np.any(constant):
                st["min"] = np.where(constant, np.asarray(st["min"], np.float64) - 1.0, st["min"])
                st["max"] = np.where(constant, np.asarray(st["max"], np.float64) + 1.0, st["max"])
        out[key] = st
    return out


def training_stats(config: Any, dataset: Any, action_frame: str, min_std: float = 1e-6) -> dict[str, dict[str, Any]]:
    """The statistics a new run's processors are made with: the dataset's, the action's those of the
    chunk-frame targets when the run learns in that frame
    (:meth:`~.data.ChunkedFrames.action_target_stats`), made safe by :func:`safe_stats` for every
    input and output of ``config`` (its MIN_MAX features widened as well)."""
    from lerobot.configs.types import NormalizationMode

    features = {**config.input_features, **config.output_features}
    min_max = {k for k, f in features.items()
               if config.normalization_mapping.get(f.type.value) is NormalizationMode.MIN_MAX}
    stats = dict(dataset.meta.stats)
    if action_frame == "chunk":
        stats[ACTION_KEY] = dataset.action_target_stats()
    return safe_stats(stats, set(features), min_std=min_std, min_max_keys=min_max)
