"""The Detector of a profile from its ``detector`` config (docs/design.md §6, §12).

``{type: learned, checkpoint: shipped:NAME | PATH, mask_threshold, min_pixels}`` is
:class:`~.learned_detector.LearnedDetector` (any camera); ``{type: ground_truth, ...}`` is the
sim's :class:`~.sim.devices.SimGroundTruthDetector` (the renderer's masks and annotated harvest
points, degraded by its options), for ablations and tests; a sim profile only. The options of each
are :data:`DETECTOR_SPEC`'s (types and ranges); a misspelt or out-of-range one is a one-line ValueError.
"""

from __future__ import annotations

from typing import Any

from harvest_bt.config_schema import Section, Variants, check_config, value
from harvest_bt.interfaces import Detector

DETECTOR_TYPES = ("learned", "ground_truth")

#: :class:`~.learned_detector.LearnedDetector`'s options
LEARNED_OPTIONS = Section({
    "checkpoint": value(str, description="a detector checkpoint folder, a train-detector run, or shipped:NAME"),
    "mask_threshold": value(float, 0.0, 1.0, description="soft-mask level kept as the instance mask"),
    "min_pixels": value(int, 0, description="smaller masks are dropped"),
    "device": value(str, description="auto (default), cpu, cuda, cuda:N, mps"),
})
#: :class:`~.sim.devices.SimGroundTruthDetector`'s options
GROUND_TRUTH_OPTIONS = Section({
    "pixel_noise": value(float, 0.0, description="std added to each harvest point (px)"),
    "confidence": value(float, 0.0, 1.0, description="score of a fully visible fruit"),
    "confidence_noise": value(float, 0.0, description="std added to the score"),
    "dropout": value(float, 0.0, 1.0, description="probability that a fruit is missed in a frame"),
    "min_pixels": value(int, 0, description="fruits with fewer visible pixels are not detected"),
})
#: a profile's ``detector`` entry
DETECTOR_SPEC = Variants({"learned": LEARNED_OPTIONS, "ground_truth": GROUND_TRUTH_OPTIONS}, default="learned")


def _checked(config: dict[str, Any], section: Section, what: str) -> dict[str, Any]:
    """``config``'s options (without ``type``), or a one-line ValueError naming the first problem."""
    options = {k: v for k, v in config.items() if k != "type"}
    problems = check_config(options, section, f"{what} detector: detector")
    if problems:
        raise ValueError(problems[0] + (f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""))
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

    return LearnedDetector(**_checked(config, LEARNED_OPTIONS, "learned"))


def make_sim_detector(config: dict[str, Any] | None, world: Any, camera: Any, seed: int) -> Detector:
    """The sim profile's detector: learned (the default type) or ground truth."""
    from .sim.devices import SimGroundTruthDetector

    config = dict(config or {})
    kind = detector_type(config)
    if kind == "learned":
        return make_learned_detector(config)
    return SimGroundTruthDetector(world, camera, seed=seed, **_checked(config, GROUND_TRUTH_OPTIONS, "ground_truth"))
