"""The Detector of a profile from its ``detector`` config (docs/design.md §6, §12).

``{type: learned, checkpoint: shipped:NAME | PATH, mask_threshold, min_pixels}`` is
:class:`~.learned_detector.LearnedDetector` (any camera); ``{type: ground_truth, ...}`` is the
sim's :class:`~.sim.devices.SimGroundTruthDetector` (the renderer's masks and annotated harvest
points, degraded by its options), for ablations and tests; a sim profile only. Unknown options are
a one-line ValueError naming them.
"""

from __future__ import annotations

import inspect
from typing import Any

from harvest_bt.interfaces import Detector

DETECTOR_TYPES = ("learned", "ground_truth")


def _checked(cls: type, options: dict[str, Any], what: str) -> dict[str, Any]:
    allowed = [p for p in inspect.signature(cls.__init__).parameters if p not in ("self", "world", "camera", "seed")]
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise ValueError(f"{what} detector: unknown option(s) {unknown} (allowed: {', '.join(allowed)})")
    return options


def detector_type(config: dict[str, Any] | None) -> str:
    """The ``type`` a detector config names (one-line ValueError for an unknown one)."""
    kind = (config or {}).get("type", "learned")
    if kind not in DETECTOR_TYPES:
        raise ValueError(f"unknown detector type {kind!r} (available: {', '.join(DETECTOR_TYPES)})")
    return kind


def make_learned_detector(config: dict[str, Any]) -> Detector:
    """The learned detector of a ``{type: learned, ...}`` config."""
    from .learned_detector import LearnedDetector

    options = {k: v for k, v in config.items() if k != "type"}
    return LearnedDetector(**_checked(LearnedDetector, options, "learned"))


def make_sim_detector(config: dict[str, Any] | None, world: Any, camera: Any, seed: int) -> Detector:
    """The sim profile's detector: learned (the default type) or ground truth."""
    from .sim.devices import SimGroundTruthDetector

    config = dict(config or {})
    kind = detector_type(config)
    if kind == "learned":
        return make_learned_detector(config)
    options = {k: v for k, v in config.items() if k != "type"}
    return SimGroundTruthDetector(world, camera, seed=seed, **_checked(SimGroundTruthDetector, options, "ground_truth"))
