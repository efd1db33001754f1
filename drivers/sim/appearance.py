"""Domain randomisation of the simulated canopy's looks, so a detector trained on its frames learns
fruit rather than one renderer (docs/design.md §12).

Two parts, both seeded:

- the **scene** (:class:`Appearance`, drawn once per canopy by :func:`draw_appearance`): the sun's
  direction, colour and strength, the camera headlight (ambient and diffuse), the sky's colours,
  the floor and bark colours, each fruit's hue, size and elongation (an ellipsoid: the vertical
  semi-axis over the horizontal ones), each leaf's colour and size. Sizes change the layout
  (:func:`randomised_layout`: a fruit keeps its stem anchor, so it still hangs from its branch);
  colours, lights and elongation are written into the MuJoCo model as it is built
  (:class:`~.assembly.CanopyModel`'s ``appearance``);
- the **camera** (:class:`ImageEffects`, drawn per frame): exposure, white balance, Gaussian blur
  and sensor noise, applied to the rendered RGB (:class:`~.render.SimRenderer`'s ``image_effects``).

:class:`AppearanceRanges` holds every range, and is the documentation of them. The default look of the
canopy (no randomisation) lies inside every range, so the deployed sim is one of the looks trained on.
"""

from __future__ import annotations

import colorsys
import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from .layout import Layout


@dataclass(frozen=True)
class AppearanceRanges:
    """The ranges the looks are drawn from (uniform unless said otherwise). Colours are HSV (hue
    0 red, 1/6 yellow, 1/3 green; saturation and value 0–1).

    Scene: ``sun_elevation``/``sun_azimuth`` (degrees; the default sun is at 68°),
    ``sun_diffuse`` (grey level of the directional light, default 0.55), ``light_tint`` (± per channel,
    relative: warm to cool light), ``headlight_ambient``/``headlight_diffuse`` (the camera-borne light:
    default 0.35/0.45), ``sky_tint`` (gain per channel on the sky gradient), ``floor_hue``/``_saturation``/
    ``_value``, ``bark_hue``/``_saturation``/``_value``; fruit: ``fruit_hue`` (0.05 orange to 0.20
    yellow-green; the default orange is 0.075), ``fruit_hue_spread`` (± per fruit around the canopy's
    hue), ``fruit_saturation``, ``fruit_value``, ``fruit_scale`` (radius factor of the canopy, each
    fruit ± ``fruit_scale_spread`` around it), ``fruit_elongation`` (vertical over horizontal semi-axis:
    oblate < 1 < prolate); leaves: ``leaf_hue``, ``leaf_hue_spread``, ``leaf_saturation``,
    ``leaf_value``, ``leaf_value_spread``, ``leaf_scale`` (blade length and width factor, each leaf ±
    ``leaf_scale_spread``).

    Camera, per frame: ``exposure`` (gain on linear intensity, drawn log-uniform), ``white_balance`` (±
    gain per channel), ``blur_sigma`` (px, Gaussian; 0 = sharp), ``noise_sigma`` (grey levels, Gaussian
    per pixel and channel).
    """

    sun_elevation: tuple[float, float] = (25.0, 85.0)
    sun_azimuth: tuple[float, float] = (0.0, 360.0)
    sun_diffuse: tuple[float, float] = (0.25, 0.85)
    light_tint: float = 0.12
    headlight_ambient: tuple[float, float] = (0.15, 0.50)
    headlight_diffuse: tuple[float, float] = (0.25, 0.60)
    sky_tint: tuple[float, float] = (0.55, 1.15)
    floor_hue: tuple[float, float] = (0.0, 1.0)
    floor_saturation: tuple[float, float] = (0.0, 0.40)
    floor_value: tuple[float, float] = (0.25, 0.80)
    bark_hue: tuple[float, float] = (0.04, 0.12)
    bark_saturation: tuple[float, float] = (0.25, 0.75)
    bark_value: tuple[float, float] = (0.15, 0.55)
    fruit_hue: tuple[float, float] = (0.05, 0.20)
    fruit_hue_spread: float = 0.015
    fruit_saturation: tuple[float, float] = (0.70, 1.0)
    fruit_value: tuple[float, float] = (0.65, 1.0)
    fruit_scale: tuple[float, float] = (0.85, 1.15)
    fruit_scale_spread: float = 0.05
    fruit_elongation: tuple[float, float] = (0.88, 1.12)
    leaf_hue: tuple[float, float] = (0.20, 0.40)
    leaf_hue_spread: float = 0.03
    leaf_saturation: tuple[float, float] = (0.45, 0.85)
    leaf_value: tuple[float, float] = (0.28, 0.60)
    leaf_value_spread: float = 0.08
    leaf_scale: tuple[float, float] = (0.80, 1.25)
    leaf_scale_spread: float = 0.10
    exposure: tuple[float, float] = (0.65, 1.45)
    white_balance: float = 0.12
    blur_sigma: tuple[float, float] = (0.0, 1.2)
    noise_sigma: tuple[float, float] = (0.0, 5.0)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "AppearanceRanges":
        """Ranges with some entries replaced (``{"fruit_hue": [0.05, 0.1]}``); one-line errors name the key."""
        known = {f.name: f for f in fields(cls)}
        out = {}
        for key, value in data.items():
            if key not in known:
                raise ValueError(f"appearance: unknown range {key!r} (allowed: {', '.join(known)})")
            default = getattr(cls(), key)
            if isinstance(default, tuple):
                if (not isinstance(value, (list, tuple)) or len(value) != 2
                        or not all(_finite_number(v) for v in value) or value[0] > value[1]):
                    raise ValueError(f"appearance: {key} must be [low, high] with low ≤ high, got {value!r}")
                out[key] = (float(value[0]), float(value[1]))
            else:
                if not _finite_number(value) or value < 0:
                    raise ValueError(f"appearance: {key} must be a number ≥ 0, got {value!r}")
                out[key] = float(value)
        return cls(**out)


def _finite_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _rgba(h: float, s: float, v: float) -> tuple[float, float, float, float]:
    r, g, b = colorsys.hsv_to_rgb(h % 1.0, min(max(s, 0.0), 1.0), min(max(v, 0.0), 1.0))
    return (r, g, b, 1.0)


@dataclass(frozen=True)
class Appearance:
    """One drawn look of a canopy (see the module doc). Colours are RGBA in 0–1; ``fruit_*`` are
    keyed by fruit id, ``leaf_*`` indexed like the layout's leaves."""

    sun_dir: tuple[float, float, float]
    sun_diffuse: tuple[float, float, float]
    headlight_ambient: tuple[float, float, float]
    headlight_diffuse: tuple[float, float, float]
    sky_rgb1: tuple[float, float, float]
    sky_rgb2: tuple[float, float, float]
    floor_rgba: tuple[float, float, float, float]
    bark_rgba: tuple[float, float, float, float]
    fruit_rgba: dict[int, tuple[float, float, float, float]] = field(default_factory=dict)
    fruit_scale: dict[int, float] = field(default_factory=dict)
    fruit_elongation: dict[int, float] = field(default_factory=dict)
    leaf_rgba: tuple[tuple[float, float, float, float], ...] = ()
    leaf_scale: tuple[float, ...] = ()


#: the sky gradient of the default look (assembly's skybox)
DEFAULT_SKY = ((0.78, 0.84, 0.90), (0.95, 0.95, 0.93))


def draw_appearance(layout: Layout, seed: int, ranges: AppearanceRanges | None = None) -> Appearance:
    """A look for ``layout``'s canopy drawn from ``ranges`` with ``seed`` (same seed, same look)."""
    r = ranges or AppearanceRanges()
    rng = np.random.default_rng([int(seed), 0xA99E])

    def u(bounds: tuple[float, float]) -> float:
        return float(rng.uniform(*bounds))

    def tint(grey: float, spread: float) -> tuple[float, float, float]:
        return tuple(float(np.clip(grey * (1.0 + rng.uniform(-spread, spread)), 0.0, 1.0)) for _ in range(3))

    elevation, azimuth = math.radians(u(r.sun_elevation)), math.radians(u(r.sun_azimuth))
    sun_dir = (-math.cos(elevation) * math.cos(azimuth), -math.cos(elevation) * math.sin(azimuth), -math.sin(elevation))
    sky_gain = [u(r.sky_tint) for _ in range(3)]
    sky1, sky2 = (tuple(float(np.clip(c * g, 0.0, 1.0)) for c, g in zip(colour, sky_gain)) for colour in DEFAULT_SKY)
    fruit_hue = u(r.fruit_hue)
    fruit_s, fruit_v = u(r.fruit_saturation), u(r.fruit_value)
    fruit_scale = u(r.fruit_scale)
    fruits_rgba, fruits_scale, fruits_elong = {}, {}, {}
    for f in layout.fruits:
        fruits_rgba[f.id] = _rgba(fruit_hue + rng.uniform(-r.fruit_hue_spread, r.fruit_hue_spread),
                                  fruit_s + rng.uniform(-0.05, 0.05), fruit_v + rng.uniform(-0.05, 0.05))
        fruits_scale[f.id] = fruit_scale * float(1.0 + rng.uniform(-r.fruit_scale_spread, r.fruit_scale_spread))
        fruits_elong[f.id] = u(r.fruit_elongation)
    leaf_h, leaf_s, leaf_v, leaf_scale = u(r.leaf_hue), u(r.leaf_saturation), u(r.leaf_value), u(r.leaf_scale)
    leaves_rgba, leaves_scale = [], []
    for _ in layout.leaves:
        leaves_rgba.append(_rgba(leaf_h + rng.uniform(-r.leaf_hue_spread, r.leaf_hue_spread), leaf_s + rng.uniform(-0.05, 0.05),
                                 leaf_v + rng.uniform(-r.leaf_value_spread, r.leaf_value_spread)))
        leaves_scale.append(leaf_scale * float(1.0 + rng.uniform(-r.leaf_scale_spread, r.leaf_scale_spread)))
    return Appearance(
        sun_dir=sun_dir, sun_diffuse=tint(u(r.sun_diffuse), r.light_tint),
        headlight_ambient=tint(u(r.headlight_ambient), r.light_tint),
        headlight_diffuse=tint(u(r.headlight_diffuse), r.light_tint),
        sky_rgb1=sky1, sky_rgb2=sky2,
        floor_rgba=_rgba(u(r.floor_hue), u(r.floor_saturation), u(r.floor_value)),
        bark_rgba=_rgba(u(r.bark_hue), u(r.bark_saturation), u(r.bark_value)),
        fruit_rgba=fruits_rgba, fruit_scale=fruits_scale, fruit_elongation=fruits_elong,
        leaf_rgba=tuple(leaves_rgba), leaf_scale=tuple(leaves_scale))


def randomised_layout(layout: Layout, appearance: Appearance) -> Layout:
    """``layout`` with the look's fruit radii and leaf sizes. A resized fruit keeps its stem anchor
    (its centre moves along the stem by the change of radius), so it hangs where it hung."""
    fruits = []
    for f in layout.fruits:
        scale = appearance.fruit_scale.get(f.id, 1.0)
        radius = f.radius * scale
        centre, anchor = np.asarray(f.centre, float), np.asarray(f.stem_anchor, float)
        stem = anchor - centre
        length = float(np.linalg.norm(stem))
        if length > 1e-9:
            centre = anchor - stem / length * (length + radius - f.radius)
        fruits.append(replace(f, radius=float(radius), centre=tuple(float(c) for c in centre)))
    leaves = []
    for i, leaf in enumerate(layout.leaves):
        s = appearance.leaf_scale[i] if i < len(appearance.leaf_scale) else 1.0
        length, width, thick = leaf.size
        leaves.append(replace(leaf, size=(float(length * s), float(width * s), float(thick))))
    return replace(layout, fruits=tuple(fruits), leaves=tuple(leaves))


@dataclass(frozen=True)
class ImageEffects:
    """The camera part of the randomisation: call it on a rendered RGB frame (uint8 H×W×3) to get
    the frame as a differently exposed, white-balanced, blurred and noisy camera would give it. Each
    call draws its own effects from the generator seeded by ``seed``."""

    ranges: AppearanceRanges = field(default_factory=AppearanceRanges)
    seed: int = 0
    _rng: np.random.Generator = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_rng", np.random.default_rng([int(self.seed), 0x1E5F]))

    def __call__(self, rgb: np.ndarray) -> np.ndarray:
        import cv2

        r, rng = self.ranges, self._rng
        low, high = r.exposure
        gain = math.exp(rng.uniform(math.log(low), math.log(high))) if low > 0 else rng.uniform(low, high)
        wb = 1.0 + rng.uniform(-r.white_balance, r.white_balance, size=3)
        linear = (rgb.astype(np.float32) / 255.0) ** 2.2
        out = np.clip(linear * np.float32(gain) * wb.astype(np.float32), 0.0, 1.0) ** (1 / 2.2) * 255.0
        sigma = float(rng.uniform(*r.blur_sigma))
        if sigma > 0.2:
            out = cv2.GaussianBlur(out, (0, 0), sigma)
        noise = float(rng.uniform(*r.noise_sigma))
        if noise > 0:
            out = out + rng.standard_normal(out.shape, dtype=np.float32) * np.float32(noise)
        return np.clip(out + 0.5, 0, 255).astype(np.uint8)


def appearance_from_config(config: Any, layout: Layout, run_seed: int) -> tuple[Appearance, ImageEffects]:
    """The sim profile's ``appearance:`` entry → (scene look, camera effects). ``config`` is a mapping:
    ``seed`` (an integer, or null/absent for the run's seed) and any :class:`AppearanceRanges` entry
    to replace (``fruit_hue: [0.05, 0.1]``). One-line ValueErrors name the bad value."""
    if not isinstance(config, dict):
        raise ValueError(f"sim profile: appearance must be a mapping (seed and ranges), got {config!r}")
    options = dict(config)
    seed = options.pop("seed", None)
    if seed is None:
        seed = run_seed
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"sim profile: appearance seed must be an integer ≥ 0 or null, got {seed!r}")
    ranges = AppearanceRanges.from_dict(options)
    return draw_appearance(layout, seed, ranges), ImageEffects(ranges, seed)
