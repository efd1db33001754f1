"""render-frames' domain randomisation, aimed at real orchard photos (docs/design.md §12): every
range in one place, :class:`RandomisationRanges`, recorded whole in the frames' metadata.

Two parts, both a function of the seeds they are given:

- the **scene** (:func:`draw_scene`, once per canopy): leaf, bark, ground and fruit textures and
  colours (red, green, yellow, orange and bicoloured fruit: blush, stripes, lenticels, dirt, a
  specular peel), fruit sizes and shapes; the sun (direction with backlight, strength, hard shadows
  or an overcast sky), a fill light from the sky, the camera headlight; the sky; render-only scenery
  outside the arm's workspace (a ground reaching the horizon, trellis posts and wires behind the
  tree, a row of background trees with distant fruit) and unlabelled hard negatives among the
  leaves (round grey or brown objects, clusters of leaves, flat fruit-coloured patches, and
  sunlit yellowish leaves among the canopy's own). It is a :class:`~.appearance.Appearance` (the
  colours and lights the canopy model already takes), the layout with the drawn sizes
  (:func:`~.appearance.randomised_layout`) and a :class:`~.dressing.SceneDressing` (the rest); the
  physics is the canopy's own (:mod:`.dressing`);
- the **image** (:class:`ImageRandomiser`, once per frame): an optional real background photo
  pasted where the render shows the far background (beyond a depth; feathered edges), then the
  photometric part by albumentations: exposure, contrast, gamma, white balance (black-body
  temperature), hue and saturation, cast shadows and a sun flare, motion or defocus blur, sensor
  noise, JPEG. It changes pixels only: masks, boxes and harvest points stay as rendered.

Hard negatives are placed clear of every fruit, of its approach line from the base and of the home
camera's line of sight to it, so they do not change which fruits are occluded, nor stand where the
hand goes; like all the dressing they collide with nothing.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from .appearance import Appearance, randomised_layout
from .dressing import (
    PREFIX,
    DressingGeom,
    DressingMaterial,
    DressingTexture,
    FruitLook,
    SceneDressing,
    bark_texture,
    fruit_texture,
    ground_texture,
    leaf_texture,
    mottle_texture,
    rgba_of_hsv,
)
from .home import home_camera_pose
from .layout import Layout

Range = tuple[float, float]
Count = tuple[int, int]
HSV = tuple[float, float, float]

_SCENE_SALT = 0x5CE4E
_IMAGE_SALT = 0x1A6E


@dataclass(frozen=True)
class FruitColour:
    """One kind of fruit colour (HSV, hue 0 red, 1/6 yellow, 1/3 green), drawn per canopy with
    probability ∝ ``weight``: the peel's ground colour; the blush a ``blush_share`` of its fruits have
    (its colour, the fraction of the surface it covers, the strength of its stripes 0–1)."""

    weight: float
    hue: Range
    saturation: Range
    value: Range
    blush_share: float = 0.0
    blush_hue: Range = (0.0, 0.0)
    blush_saturation: Range = (0.0, 0.0)
    blush_value: Range = (0.0, 0.0)
    blush_cover: Range = (0.0, 0.0)
    stripes: Range = (0.0, 0.0)


def _fruit_colours() -> dict[str, FruitColour]:
    return {
        "red": FruitColour(0.28, (-0.03, 0.02), (0.60, 0.95), (0.30, 0.75), 1.0, (-0.04, 0.01), (0.70, 1.0),
                           (0.20, 0.50), (0.50, 1.0), (0.0, 0.8)),
        "bicoloured": FruitColour(0.30, (0.11, 0.22), (0.35, 0.80), (0.60, 0.95), 1.0, (-0.03, 0.04), (0.60, 0.95),
                                  (0.35, 0.80), (0.20, 0.80), (0.2, 1.0)),
        "green": FruitColour(0.15, (0.19, 0.30), (0.40, 0.85), (0.45, 0.85), 0.2, (0.0, 0.06), (0.30, 0.60),
                             (0.50, 0.80), (0.05, 0.30), (0.0, 0.3)),
        "yellow": FruitColour(0.12, (0.11, 0.17), (0.45, 0.85), (0.70, 1.0), 0.2, (0.03, 0.08), (0.50, 0.80),
                              (0.60, 0.90), (0.05, 0.30), (0.0, 0.3)),
        "orange": FruitColour(0.15, (0.05, 0.10), (0.75, 1.0), (0.75, 1.0)),
    }


@dataclass(frozen=True)
class RandomisationRanges:
    """Every range of render-frames' randomisation (uniform unless said otherwise; ``Count``s are
    integer ranges, both ends included; ``*_share`` are probabilities; a ``*_spread`` is ± per item
    around the canopy's draw). Colours are HSV 0–1; lengths in metres (x: away from the robot base,
    towards the tree; the arm's workspace ends at x = 1.05 m and |y| = 0.75 m).

    Light: a canopy is sunny with ``sunny_share`` (the sun casts hard shadows, diffuse
    ``sun_diffuse``) or overcast (no shadows, ``overcast_diffuse``); ``sun_elevation``/``sun_azimuth``
    (degrees; azimuth 0 lights the tree from behind, towards the camera: backlight), ``sun_specular``,
    ``light_tint`` (± per channel, warm to cool), ``fill_diffuse`` (a shadowless light from the sky,
    tilted up to ``fill_tilt`` from the vertical), ``headlight_ambient``/``headlight_diffuse`` (the
    camera-borne light), ``shadow_size`` (shadow map texels). Sky: ``sky_hue``/``_saturation``/
    ``_value`` at the zenith (saturation × 0.3 when overcast), the horizon's saturation ×
    ``horizon_saturation`` and value × ``horizon_brightening``.

    Fruit: ``fruit_colours`` (the kinds), ``fruit_hue_spread``/``fruit_saturation_spread``/
    ``fruit_value_spread``, ``blush_hue_spread``/``blush_value_spread``/``blush_cover_spread``,
    ``fruit_scale`` (radius factor per canopy, ± ``fruit_scale_spread``; the fruit keeps its stem
    anchor), ``fruit_elongation`` (vertical over horizontal semi-axis), ``fruit_specular``/
    ``fruit_shininess`` (the peel's highlight, ± ``peel_spread``), ``lenticels`` (density),
    ``dirt_share`` of fruits with ``dirt`` (fraction of the surface), ``fruit_texture_size`` (texels
    per cube face).

    Leaves and bark: ``leaf_hue``/``leaf_saturation``/``leaf_value`` (± ``leaf_hue_spread``/
    ``leaf_saturation_spread``/``leaf_value_spread``), ``leaf_scale`` (± ``leaf_scale_spread``),
    ``leaf_specular``/``leaf_shininess``, ``leaf_veins`` (texture contrast), ``sunlit_leaf_share`` of
    the leaves in ``sunlit_leaf_hue``/``_saturation``/``_value`` (bright yellowish: hard negatives);
    ``bark_hue``/``_saturation``/``_value``, ``bark_contrast``.

    Ground: ``grass`` (share of the surface), ``grass_hue``/``_saturation``/``_value``, ``soil_hue``/
    ``_saturation``/``_value``, ``ground_tile`` (m per texture tile). Scenery (outside the arm's
    workspace): ``wires`` (``wire_offset`` behind the trunk, at least 1.08 m out; ``wire_height``,
    ``wire_radius``, grey ``wire_grey``), ``posts`` in the row (``post_distance`` sideways,
    ``post_offset`` along x from the trunk, ``post_radius``, ``post_height``; concrete, grey
    ``concrete_grey``, for ``concrete_post_share`` of them, else wood ``wood_hue``/``_saturation``/
    ``_value``), ``background_trees`` spread over ``background_row_width`` in a row
    ``background_row`` m out (± ``background_jitter`` in x, twice that in y), trunks
    ``background_trunk_height`` by ``background_trunk_radius``, each with ``background_blobs`` foliage
    blobs (semi-axes ``background_blob_radius``, up to ``background_crown_top`` high, value ×
    ``background_blob_value``) and ``background_fruits`` fruits of ``background_fruit_radius``;
    colours mixed with the horizon's by ``haze``.

    Hard negatives, in the canopy's box (``negative_x`` from the base to the trunk + 5 cm,
    ``negative_y``, ``negative_z``): ``round_negatives`` of ``round_negative_radius`` (semi-axes ×
    ``round_negative_aspect``), grey (saturation up to ``grey_saturation``, ``grey_value``) or brown
    (``brown_hue``/``_saturation``/``_value``) with ``grey_share``; ``leaf_clusters`` of
    ``cluster_leaves`` leaves of ``cluster_leaf_length`` within ``cluster_radius``; ``fruit_patches``
    (flat, coloured as any kind of fruit) of ``patch_size`` (half extent).

    Image, per frame: with ``--backgrounds``, a photo behind ``background_share`` of the frames,
    where the rendered depth is beyond ``background_depth``, zoomed ``background_zoom``, mirrored for
    ``background_mirror_share``, gain ``background_gain``, edges feathered by a Gaussian of
    ``background_feather`` px. Photometric (albumentations; ``p_*`` how often each applies):
    ``brightness``/``contrast`` (RandomBrightnessContrast), ``gamma`` (RandomGamma, %),
    ``white_balance`` (PlanckianJitter, kelvin), ``hue_shift``/``saturation_shift``
    (HueSaturationValue), ``shadows`` of ``shadow_intensity`` (RandomShadow), a sun flare of
    ``sun_flare_radius`` px with ``sun_flare_circles`` (RandomSunFlare), ``motion_blur`` (MotionBlur
    kernel px), ``defocus`` (GaussianBlur σ px), ``iso_intensity``/``iso_colour_shift`` (ISONoise),
    ``noise_std`` (GaussNoise, of full scale), ``jpeg_quality`` (ImageCompression).
    """

    # light
    sunny_share: float = 0.7
    sun_elevation: Range = (10.0, 85.0)
    sun_azimuth: Range = (0.0, 360.0)
    sun_diffuse: Range = (0.5, 1.0)
    overcast_diffuse: Range = (0.1, 0.4)
    sun_specular: Range = (0.05, 0.5)
    light_tint: float = 0.12
    fill_diffuse: Range = (0.0, 0.35)
    fill_tilt: float = 0.3
    headlight_ambient: Range = (0.15, 0.50)
    headlight_diffuse: Range = (0.0, 0.45)
    shadow_size: int = 2048
    # sky
    sky_hue: Range = (0.53, 0.64)
    sky_saturation: Range = (0.05, 0.70)
    sky_value: Range = (0.60, 1.0)
    horizon_saturation: Range = (0.2, 0.6)
    horizon_brightening: Range = (1.0, 1.25)
    # fruit
    fruit_colours: dict[str, FruitColour] = field(default_factory=_fruit_colours)
    fruit_hue_spread: float = 0.015
    fruit_saturation_spread: float = 0.05
    fruit_value_spread: float = 0.08
    blush_hue_spread: float = 0.01
    blush_value_spread: float = 0.05
    blush_cover_spread: float = 0.1
    fruit_scale: Range = (0.85, 1.15)
    fruit_scale_spread: float = 0.05
    fruit_elongation: Range = (0.88, 1.12)
    fruit_specular: Range = (0.05, 0.7)
    fruit_shininess: Range = (0.1, 0.9)
    peel_spread: float = 0.1
    lenticels: Range = (0.0, 1.0)
    dirt_share: float = 0.25
    dirt: Range = (0.02, 0.15)
    fruit_texture_size: int = 64
    # leaves and bark
    leaf_hue: Range = (0.18, 0.40)
    leaf_hue_spread: float = 0.03
    leaf_saturation: Range = (0.35, 0.85)
    leaf_saturation_spread: float = 0.05
    leaf_value: Range = (0.25, 0.70)
    leaf_value_spread: float = 0.08
    leaf_scale: Range = (0.80, 1.25)
    leaf_scale_spread: float = 0.10
    leaf_specular: Range = (0.0, 0.5)
    leaf_shininess: Range = (0.1, 0.7)
    leaf_veins: Range = (0.1, 0.6)
    sunlit_leaf_share: Range = (0.0, 0.3)
    sunlit_leaf_hue: Range = (0.13, 0.22)
    sunlit_leaf_saturation: Range = (0.35, 0.75)
    sunlit_leaf_value: Range = (0.65, 0.95)
    bark_hue: Range = (0.04, 0.12)
    bark_saturation: Range = (0.15, 0.60)
    bark_value: Range = (0.12, 0.50)
    bark_contrast: Range = (0.2, 0.6)
    # ground and scenery
    grass: Range = (0.0, 1.0)
    grass_hue: Range = (0.15, 0.33)
    grass_saturation: Range = (0.30, 0.75)
    grass_value: Range = (0.20, 0.60)
    soil_hue: Range = (0.04, 0.12)
    soil_saturation: Range = (0.15, 0.55)
    soil_value: Range = (0.15, 0.55)
    ground_tile: Range = (0.4, 1.2)
    wires: Count = (0, 4)
    wire_offset: Range = (0.06, 0.20)
    wire_height: Range = (0.35, 1.9)
    wire_radius: Range = (0.0012, 0.0025)
    wire_grey: Range = (0.45, 0.8)
    posts: Count = (0, 3)
    post_distance: Range = (0.9, 2.8)
    post_offset: Range = (-0.05, 0.12)
    post_radius: Range = (0.035, 0.065)
    post_height: Range = (1.6, 2.8)
    concrete_post_share: float = 0.3
    concrete_grey: Range = (0.45, 0.75)
    wood_hue: Range = (0.06, 0.11)
    wood_saturation: Range = (0.2, 0.5)
    wood_value: Range = (0.25, 0.6)
    background_trees: Count = (2, 6)
    background_row: Range = (2.4, 3.6)
    background_row_width: float = 7.0
    background_jitter: float = 0.15
    background_trunk_height: Range = (0.6, 1.0)
    background_trunk_radius: Range = (0.04, 0.08)
    background_blobs: Count = (5, 10)
    background_blob_radius: Range = (0.15, 0.45)
    background_crown_top: float = 2.6
    background_blob_value: Range = (0.8, 1.3)
    background_fruits: Count = (0, 10)
    background_fruit_radius: Range = (0.033, 0.045)
    haze: Range = (0.2, 0.6)
    # hard negatives
    negative_x: float = 0.45
    negative_y: Range = (-0.45, 0.45)
    negative_z: Range = (0.2, 1.0)
    round_negatives: Count = (0, 4)
    round_negative_radius: Range = (0.02, 0.05)
    round_negative_aspect: Range = (0.85, 1.15)
    grey_share: float = 0.5
    grey_saturation: float = 0.15
    grey_value: Range = (0.1, 0.7)
    brown_hue: Range = (0.05, 0.11)
    brown_saturation: Range = (0.3, 0.6)
    brown_value: Range = (0.15, 0.5)
    leaf_clusters: Count = (0, 3)
    cluster_leaves: Count = (5, 9)
    cluster_leaf_length: Range = (0.03, 0.06)
    cluster_radius: Range = (0.03, 0.05)
    fruit_patches: Count = (0, 3)
    patch_size: Range = (0.01, 0.04)
    # image: background photos
    background_share: float = 0.8
    background_depth: Range = (1.5, 6.0)
    background_zoom: Range = (1.0, 2.0)
    background_mirror_share: float = 0.5
    background_gain: Range = (0.6, 1.3)
    background_feather: Range = (0.5, 2.5)
    # image: photometric (albumentations)
    p_exposure: float = 0.8
    brightness: Range = (-0.25, 0.35)
    contrast: Range = (-0.25, 0.30)
    p_gamma: float = 0.5
    gamma: Range = (70.0, 150.0)
    p_white_balance: float = 0.6
    white_balance: Count = (3500, 9000)
    p_hue: float = 0.3
    hue_shift: Range = (-6.0, 6.0)
    saturation_shift: Range = (-25.0, 25.0)
    p_shadow: float = 0.1
    shadows: Count = (1, 2)
    shadow_intensity: Range = (0.2, 0.5)
    p_sun_flare: float = 0.08
    sun_flare_radius: int = 160
    sun_flare_circles: Count = (3, 8)
    p_motion_blur: float = 0.25
    motion_blur: Count = (3, 9)
    p_defocus: float = 0.15
    defocus: Range = (0.5, 1.8)
    p_iso_noise: float = 0.4
    iso_intensity: Range = (0.1, 0.5)
    iso_colour_shift: Range = (0.01, 0.05)
    p_gauss_noise: float = 0.3
    noise_std: Range = (0.005, 0.03)
    p_jpeg: float = 0.6
    jpeg_quality: Count = (40, 95)

    def as_dict(self) -> dict[str, Any]:
        """Every range as JSON values (tuples as lists), as the frames' metadata records them."""
        return json_ready(asdict(self))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "RandomisationRanges":
        """Ranges with some entries replaced (``{"sunny_share": 1.0, "wires": [2, 2]}``; a
        ``fruit_colours`` entry replaces the kinds it names, field by field); :meth:`as_dict`'s output
        gives the ranges back. One-line ValueErrors name the key."""
        default = cls()
        out: dict[str, Any] = {}
        known = {f.name for f in fields(cls)}
        for key, value in data.items():
            if key not in known:
                raise ValueError(f"randomisation: unknown range {key!r} (allowed: {', '.join(sorted(known))})")
            if key == "fruit_colours":
                out[key] = _fruit_colours_from(value, default.fruit_colours)
            else:
                out[key] = _checked(f"randomisation: {key}", value, getattr(default, key))
        return replace(default, **out)


def _fruit_colours_from(value: Any, default: dict[str, FruitColour]) -> dict[str, FruitColour]:
    if not isinstance(value, dict) or not value:
        raise ValueError(f"randomisation: fruit_colours must be a mapping of kinds, got {value!r}")
    kinds = dict(default)
    names = {f.name for f in fields(FruitColour)}
    for kind, entries in value.items():
        if not isinstance(entries, dict):
            raise ValueError(f"randomisation: fruit_colours.{kind} must be a mapping, got {entries!r}")
        unknown = set(entries) - names
        if unknown:
            raise ValueError(f"randomisation: fruit_colours.{kind}: unknown {sorted(unknown)} (allowed: {sorted(names)})")
        base = kinds.get(kind)
        if base is None and set(entries) < {"weight", "hue", "saturation", "value"}:
            raise ValueError(f"randomisation: fruit_colours.{kind} is a new kind: give at least weight, hue, "
                             "saturation and value")
        base = base or FruitColour(0.0, (0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
        kinds[kind] = replace(base, **{k: _checked(f"randomisation: fruit_colours.{kind}.{k}", v, getattr(base, k))
                                       for k, v in entries.items()})
    return kinds


def _checked(what: str, value: Any, default: Any) -> Any:
    """``value`` in the form of ``default`` (a number, or a [low, high] pair with low ≤ high)."""
    def number(v: Any) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)

    if isinstance(default, tuple):
        if not (isinstance(value, (list, tuple)) and len(value) == 2 and all(number(v) for v in value)
                and value[0] <= value[1]):
            raise ValueError(f"{what} must be [low, high] with low ≤ high, got {value!r}")
        if isinstance(default[0], int) and not isinstance(default[0], bool):
            if any(v != int(v) for v in value):
                raise ValueError(f"{what} must be two integers, got {value!r}")
            return (int(value[0]), int(value[1]))
        return (float(value[0]), float(value[1]))
    if not number(value) or value < 0:
        raise ValueError(f"{what} must be a number ≥ 0, got {value!r}")
    return int(value) if isinstance(default, int) else float(value)


def json_ready(value: Any) -> Any:
    """``value`` with tuples as lists and numpy scalars as Python numbers (JSON-serialisable)."""
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


@dataclass(frozen=True)
class Scene:
    """One canopy's drawn scene: the look the canopy model takes, the layout with the drawn sizes, the
    dressing, and (in ``dressing.record``) what was drawn."""

    appearance: Appearance
    layout: Layout
    dressing: SceneDressing


def _approach_and_sight_segments(layout: Layout) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """(start, end, fruit radius) of every fruit's approach line (50 cm towards the base) and of the
    home camera's line of sight to it."""
    camera = home_camera_pose()[:3, 3]
    segments = []
    for f in layout.fruits:
        c = np.asarray(f.centre, float)
        radial = np.array([c[0], c[1], 0.0])
        radial /= max(float(np.linalg.norm(radial)), 1e-9)
        segments.append((c, c - 0.5 * radial, f.radius))
        segments.append((c, camera, f.radius))
    return segments


def _clear(p: np.ndarray, size: float, layout: Layout, segments: list[tuple[np.ndarray, np.ndarray, float]]) -> bool:
    """Whether an object of radius ``size`` at ``p`` stays clear of every fruit and segment."""
    for f in layout.fruits:
        if np.linalg.norm(p - np.asarray(f.centre)) < size + f.radius + 0.02:
            return False
    for a, b, radius in segments:
        ab = b - a
        t = float(np.clip((p - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0))
        if np.linalg.norm(p - (a + t * ab)) < size + radius + 0.03:
            return False
    return True


def _spread(rng: np.random.Generator, spread: float) -> float:
    """A uniform draw in ± ``spread``."""
    return float(rng.uniform(-spread, spread))


def _random_quat(rng: np.random.Generator) -> tuple[float, float, float, float]:
    q = rng.normal(size=4)
    return tuple(float(x) for x in q / np.linalg.norm(q))


class _Draws:
    """The drawing helpers of one scene: uniform values and counts from ranges, light tints."""

    def __init__(self, ranges: RandomisationRanges, rng: np.random.Generator) -> None:
        self.r, self.rng = ranges, rng

    def u(self, bounds: Sequence[float]) -> float:
        return float(self.rng.uniform(bounds[0], bounds[1]))

    def count(self, bounds: Count) -> int:
        return int(self.rng.integers(bounds[0], bounds[1] + 1))

    def tint(self, grey: float) -> tuple[float, float, float]:
        """``grey`` with ± ``light_tint`` per channel (warm to cool light)."""
        spread = self.r.light_tint
        return tuple(float(np.clip(grey * (1.0 + self.rng.uniform(-spread, spread)), 0.0, 1.0)) for _ in range(3))


@dataclass(frozen=True)
class _Fruit:
    """The canopy's drawn fruit: its kind, ground and blush colours, and each fruit's look."""

    kind: str
    ground: tuple[float, float, float]
    blush: tuple[float, float, float]
    looks: dict[int, FruitLook]
    rgba: dict[int, tuple[float, float, float, float]]
    scale: dict[int, float]
    elongation: dict[int, float]

    @property
    def far_rgba(self) -> tuple[float, float, float, float]:
        """What a fruit shows from afar: the blush when most of the canopy's fruits have one, else the ground colour."""
        blushed = sum(look.blush is not None for look in self.looks.values())
        return rgba_of_hsv(*(self.blush if 2 * blushed > len(self.looks) else self.ground))


def _draw_fruit(layout: Layout, d: _Draws) -> _Fruit:
    """The canopy's kind of fruit (by the kinds' weights) and each fruit's peel, size and shape."""
    r, rng = d.r, d.rng
    kinds = list(r.fruit_colours)
    weights = np.array([r.fruit_colours[k].weight for k in kinds], float)
    kind = kinds[int(rng.choice(len(kinds), p=weights / weights.sum()))]
    colour = r.fruit_colours[kind]
    base = (d.u(colour.hue), d.u(colour.saturation), d.u(colour.value))
    blush = (d.u(colour.blush_hue), d.u(colour.blush_saturation), d.u(colour.blush_value))
    cover, stripes = d.u(colour.blush_cover), d.u(colour.stripes)
    canopy_scale, specular, shininess = d.u(r.fruit_scale), d.u(r.fruit_specular), d.u(r.fruit_shininess)
    looks, rgba, scale, elongation = {}, {}, {}, {}
    for f in layout.fruits:
        ground = (base[0] + _spread(rng, r.fruit_hue_spread), base[1] + _spread(rng, r.fruit_saturation_spread),
                  base[2] + _spread(rng, r.fruit_value_spread))
        has_blush = bool(rng.random() < colour.blush_share)
        axis = rng.normal(size=3)
        looks[f.id] = FruitLook(
            ground=tuple(float(x) for x in ground),
            blush=(float(blush[0] + _spread(rng, r.blush_hue_spread)), blush[1],
                   float(blush[2] + _spread(rng, r.blush_value_spread))) if has_blush else None,
            blush_cover=float(np.clip(cover + _spread(rng, r.blush_cover_spread), 0.0, 1.0)),
            blush_axis=tuple(float(x) for x in axis / np.linalg.norm(axis)), stripes=stripes,
            lenticels=d.u(r.lenticels), dirt=d.u(r.dirt) if rng.random() < r.dirt_share else 0.0,
            dimples=1.0 if kind == "orange" else 0.0,
            specular=float(np.clip(specular + _spread(rng, r.peel_spread), 0.0, 1.0)),
            shininess=float(np.clip(shininess + _spread(rng, r.peel_spread), 0.0, 1.0)))
        rgba[f.id] = rgba_of_hsv(*ground)
        scale[f.id] = canopy_scale * float(1.0 + _spread(rng, r.fruit_scale_spread))
        elongation[f.id] = d.u(r.fruit_elongation)
    return _Fruit(kind, base, blush, looks, rgba, scale, elongation)


def _draw_leaves(layout: Layout, d: _Draws) -> tuple[HSV, list[tuple[float, ...]], list[float], int]:
    """(the canopy's leaf HSV, each leaf's RGBA, each leaf's size factor, how many are sunlit)."""
    r, rng = d.r, d.rng
    h, s, v, scale = d.u(r.leaf_hue), d.u(r.leaf_saturation), d.u(r.leaf_value), d.u(r.leaf_scale)
    sunlit_share = d.u(r.sunlit_leaf_share)
    rgba, scales, sunlit = [], [], 0
    for _ in layout.leaves:
        if rng.random() < sunlit_share:
            sunlit += 1
            rgba.append(rgba_of_hsv(d.u(r.sunlit_leaf_hue), d.u(r.sunlit_leaf_saturation), d.u(r.sunlit_leaf_value)))
        else:
            rgba.append(rgba_of_hsv(h + _spread(rng, r.leaf_hue_spread), s + _spread(rng, r.leaf_saturation_spread),
                                    v + _spread(rng, r.leaf_value_spread)))
        scales.append(scale * float(1.0 + _spread(rng, r.leaf_scale_spread)))
    return (h, s, v), rgba, scales, sunlit


def _canopy_materials(layout: Layout, fruit: _Fruit, grass_hsv: HSV, soil_hsv: HSV, d: _Draws
                      ) -> tuple[list[DressingTexture], list[DressingMaterial], dict[str, tuple[str, Any]]]:
    """Textures and materials of the canopy's own geoms (fruit, leaves, bark) and of the ground and the
    far foliage, and which canopy geom takes which (geom name → (material, RGBA or None))."""
    r, rng = d.r, d.rng
    textures, materials, assigned = [], [], {}
    n = int(r.fruit_texture_size)
    for f in layout.fruits:
        look, name = fruit.looks[f.id], f"{PREFIX}fruit_{f.id}"
        textures.append(DressingTexture(name, "cube", fruit_texture(look, n, rng)))
        materials.append(DressingMaterial(name, name, look.specular, look.shininess))
        assigned[f"fruit_{f.id}"] = (name, (1.0, 1.0, 1.0, 1.0))   # white: the texture is the colour
    specular, shininess = d.u(r.leaf_specular), d.u(r.leaf_shininess)
    for k in range(3):
        textures.append(DressingTexture(f"{PREFIX}leaf_{k}", "2d", leaf_texture(64, d.u(r.leaf_veins), rng)))
        materials.append(DressingMaterial(f"{PREFIX}leaf_{k}", f"{PREFIX}leaf_{k}", specular, shininess))
    for i in range(len(layout.leaves)):
        assigned[f"leaf_{i}"] = (f"{PREFIX}leaf_{i % 3}", None)
    textures.append(DressingTexture(f"{PREFIX}bark", "2d", bark_texture(64, d.u(r.bark_contrast), rng)))
    materials.append(DressingMaterial(f"{PREFIX}bark", f"{PREFIX}bark", 0.05, 0.1))
    for name in ("trunk", *(f"branch_{i}" for i in range(len(layout.branches)))):
        assigned[name] = (f"{PREFIX}bark", None)
    tile = d.u(r.ground_tile)
    textures.append(DressingTexture(f"{PREFIX}ground", "2d", ground_texture(128, d.u(r.grass), grass_hsv, soil_hsv, rng)))
    materials.append(DressingMaterial(f"{PREFIX}ground", f"{PREFIX}ground", 0.02, 0.05, (1.0 / tile, 1.0 / tile), True))
    textures.append(DressingTexture(f"{PREFIX}foliage", "cube", mottle_texture(64, 0.6, rng)))
    materials.append(DressingMaterial(f"{PREFIX}foliage", f"{PREFIX}foliage", 0.0, 0.1))
    return textures, materials, assigned


def _scenery(layout: Layout, fruit: _Fruit, leaf_hsv: HSV, bark: tuple[float, ...], horizon: HSV, d: _Draws
             ) -> tuple[list[DressingGeom], dict[str, int]]:
    """The render-only scenery outside the arm's workspace: the ground to the horizon, trellis wires
    behind the trunk, posts along the row, a row of background trees with distant fruit."""
    r, rng = d.r, d.rng

    def hazed(rgba: tuple[float, ...], amount: float) -> tuple[float, float, float, float]:
        return tuple(float((1 - amount) * c + amount * hc) for c, hc in zip(rgba[:3], horizon)) + (1.0,)

    geoms = [DressingGeom(f"{PREFIX}ground", "plane", (12.0, 12.0, 0.05), (1.0, 1.0, 1.0, 1.0),
                          material=f"{PREFIX}ground", castshadow=False)]
    trunk_x = float(layout.trunk.p0[0])
    wires = d.count(r.wires)
    wire_x = max(1.08, trunk_x + d.u(r.wire_offset))   # the workspace ends at x = 1.05 m
    for k in range(wires):
        z, radius, grey = d.u(r.wire_height), d.u(r.wire_radius), d.u(r.wire_grey)
        geoms.append(DressingGeom(f"{PREFIX}wire_{k}", "capsule", (radius,), (grey, grey * 0.97, grey * 0.92, 1.0),
                                  fromto=(wire_x, -6.0, z, wire_x, 6.0, z), castshadow=False))
    posts = d.count(r.posts)
    for k in range(posts):
        y = float(rng.choice([-1.0, 1.0])) * d.u(r.post_distance)
        x, height, radius = trunk_x + d.u(r.post_offset), d.u(r.post_height), d.u(r.post_radius)
        name = f"{PREFIX}post_{k}"
        if rng.random() < r.concrete_post_share:
            grey = d.u(r.concrete_grey)
            geoms.append(DressingGeom(name, "box", (radius, radius, height / 2), (grey, grey, grey * 0.96, 1.0),
                                      pos=(x, y, height / 2)))
        else:
            wood = rgba_of_hsv(d.u(r.wood_hue), d.u(r.wood_saturation), d.u(r.wood_value))
            geoms.append(DressingGeom(name, "cylinder", (radius,), wood, fromto=(x, y, 0.0, x, y, height),
                                      material=f"{PREFIX}bark"))
    trees, far_fruits = d.count(r.background_trees), 0
    row, haze = d.u(r.background_row), d.u(r.haze)
    leaf_h, leaf_s, leaf_v = leaf_hsv
    jitter, half_width = r.background_jitter, r.background_row_width / 2
    for k, y0 in enumerate(np.linspace(-half_width, half_width, trees) if trees > 1 else np.zeros(trees)):
        x, y = row + _spread(rng, jitter), float(y0) + _spread(rng, 2 * jitter)
        top = d.u(r.background_trunk_height)
        geoms.append(DressingGeom(f"{PREFIX}tree_{k}_trunk", "capsule", (d.u(r.background_trunk_radius),), hazed(bark, haze),
                                  fromto=(x, y, 0.0, x, y, top), material=f"{PREFIX}bark", castshadow=False))
        blobs = []
        for b in range(d.count(r.background_blobs)):
            centre = np.array([x + _spread(rng, 2 * jitter), y + _spread(rng, 4 * jitter),
                               d.u((top + 0.1, max(top + 0.1, r.background_crown_top)))])
            radii = np.array([d.u(r.background_blob_radius) for _ in range(3)])
            blobs.append((centre, radii))
            green = rgba_of_hsv(leaf_h + _spread(rng, r.leaf_hue_spread), leaf_s, leaf_v * d.u(r.background_blob_value))
            geoms.append(DressingGeom(f"{PREFIX}tree_{k}_blob_{b}", "ellipsoid", tuple(float(v) for v in radii),
                                      hazed(green, haze), pos=tuple(float(v) for v in centre),
                                      material=f"{PREFIX}foliage", castshadow=False))
        for j in range(d.count(r.background_fruits)):
            centre, radii = blobs[int(rng.integers(len(blobs)))]
            direction = rng.normal(size=3)
            direction[0] = -abs(direction[0]) - 0.3          # on the side facing the robot
            direction /= np.linalg.norm(direction)
            geoms.append(DressingGeom(f"{PREFIX}tree_{k}_fruit_{j}", "sphere", (d.u(r.background_fruit_radius),),
                                      hazed(fruit.far_rgba, haze),
                                      pos=tuple(float(v) for v in centre + direction * radii * 0.97), castshadow=False))
            far_fruits += 1
    return geoms, {"wires": wires, "posts": posts, "background_trees": trees, "background_fruits": far_fruits}


def _negatives(layout: Layout, leaf_rgba: list, d: _Draws) -> tuple[list[DressingGeom], dict[str, int]]:
    """Unlabelled hard negatives among the leaves, clear of the fruits, their approach lines and the
    home camera's view of them: grey or brown round objects, clusters of leaves, flat fruit-coloured
    patches."""
    r, rng = d.r, d.rng
    segments = _approach_and_sight_segments(layout)
    low = np.array([r.negative_x, r.negative_y[0], r.negative_z[0]])
    high = np.array([float(layout.trunk.p0[0]) + 0.05, r.negative_y[1], r.negative_z[1]])

    def place(size: float) -> tuple[float, float, float] | None:
        for _ in range(40):
            p = rng.uniform(low, high)
            if _clear(p, size, layout, segments):
                return tuple(float(v) for v in p)
        return None

    geoms, placed = [], {"round": 0, "leaf_cluster": 0, "patch": 0}
    for k in range(d.count(r.round_negatives)):
        radius = d.u(r.round_negative_radius)
        p = place(radius)
        if p is None:
            continue
        # grey or brown (stones, knots, galls): no kind of fruit has these colours
        rgba = (rgba_of_hsv(d.u((0.0, 1.0)), d.u((0.0, r.grey_saturation)), d.u(r.grey_value)) if rng.random() < r.grey_share
                else rgba_of_hsv(d.u(r.brown_hue), d.u(r.brown_saturation), d.u(r.brown_value)))
        aspect = r.round_negative_aspect
        geoms.append(DressingGeom(f"{PREFIX}negative_round_{k}", "ellipsoid",
                                  (radius, radius * d.u(aspect), radius * d.u(aspect)), rgba,
                                  pos=p, quat=_random_quat(rng)))
        placed["round"] += 1
    for k in range(d.count(r.leaf_clusters)):
        spread = d.u(r.cluster_radius)
        p = place(spread + 0.03)
        if p is None:
            continue
        for j in range(d.count(r.cluster_leaves)):
            offset = rng.normal(size=3)
            offset *= spread * rng.uniform(0.3, 1.0) / np.linalg.norm(offset)
            length = d.u(r.cluster_leaf_length)
            geoms.append(DressingGeom(f"{PREFIX}negative_cluster_{k}_{j}", "ellipsoid", (length / 2, length / 4, 0.0015),
                                      leaf_rgba[int(rng.integers(len(leaf_rgba)))],
                                      pos=tuple(float(v) for v in np.asarray(p) + offset), quat=_random_quat(rng),
                                      material=f"{PREFIX}leaf_{j % 3}"))
        placed["leaf_cluster"] += 1
    kinds = list(r.fruit_colours.values())
    for k in range(d.count(r.fruit_patches)):
        half = (d.u(r.patch_size), d.u(r.patch_size))
        p = place(max(half))
        if p is None:
            continue
        colour = kinds[int(rng.integers(len(kinds)))]
        geoms.append(DressingGeom(f"{PREFIX}negative_patch_{k}", "box", (half[0], half[1], 0.001),
                                  rgba_of_hsv(d.u(colour.hue), d.u(colour.saturation), d.u(colour.value)),
                                  pos=p, quat=_random_quat(rng)))
        placed["patch"] += 1
    return geoms, placed


def draw_scene(layout: Layout, seed: int, ranges: RandomisationRanges | None = None) -> Scene:
    """The scene part of the randomisation for ``layout``'s canopy, drawn from ``ranges`` with
    ``seed`` (same seed, same scene)."""
    r = ranges or RandomisationRanges()
    d = _Draws(r, np.random.default_rng([int(seed), _SCENE_SALT]))
    # light and sky
    sunny = bool(d.rng.random() < r.sunny_share)
    elevation, azimuth = math.radians(d.u(r.sun_elevation)), math.radians(d.u(r.sun_azimuth))
    sun_dir = (-math.cos(elevation) * math.cos(azimuth), -math.cos(elevation) * math.sin(azimuth), -math.sin(elevation))
    sun = d.tint(d.u(r.sun_diffuse) if sunny else d.u(r.overcast_diffuse))
    fill = d.tint(d.u(r.fill_diffuse))
    fill_dir = (_spread(d.rng, r.fill_tilt), _spread(d.rng, r.fill_tilt), -1.0)
    sky_h, sky_s, sky_v = d.u(r.sky_hue), d.u(r.sky_saturation) * (1.0 if sunny else 0.3), d.u(r.sky_value)
    zenith = rgba_of_hsv(sky_h, sky_s, sky_v)[:3]
    horizon = rgba_of_hsv(sky_h, sky_s * d.u(r.horizon_saturation), sky_v * d.u(r.horizon_brightening))[:3]
    # the canopy's colours and sizes
    fruit = _draw_fruit(layout, d)
    leaf_hsv, leaf_rgba, leaf_scale, sunlit = _draw_leaves(layout, d)
    bark = rgba_of_hsv(d.u(r.bark_hue), d.u(r.bark_saturation), d.u(r.bark_value))
    grass = (d.u(r.grass_hue), d.u(r.grass_saturation), d.u(r.grass_value))
    soil = (d.u(r.soil_hue), d.u(r.soil_saturation), d.u(r.soil_value))
    appearance = Appearance(
        sun_dir=sun_dir, sun_diffuse=sun, headlight_ambient=d.tint(d.u(r.headlight_ambient)),
        headlight_diffuse=d.tint(d.u(r.headlight_diffuse)), sky_rgb1=zenith, sky_rgb2=horizon,
        floor_rgba=rgba_of_hsv(*soil), bark_rgba=bark, fruit_rgba=fruit.rgba, fruit_scale=fruit.scale,
        fruit_elongation=fruit.elongation, leaf_rgba=tuple(leaf_rgba), leaf_scale=tuple(leaf_scale))
    sized = randomised_layout(layout, appearance)
    # the dressing
    textures, materials, assigned = _canopy_materials(sized, fruit, grass, soil, d)
    scenery, scenery_record = _scenery(sized, fruit, leaf_hsv, bark, horizon, d)
    negatives, placed = _negatives(sized, leaf_rgba, d)
    record = {"fruit_colour": fruit.kind, "sunny": sunny, "sun_elevation": round(math.degrees(elevation), 1),
              "sun_azimuth": round(math.degrees(azimuth), 1), "sunlit_leaves": sunlit, **scenery_record,
              "negatives": placed}
    dressing = SceneDressing(
        textures=tuple(textures), materials=tuple(materials), geom_materials=assigned,
        geoms=tuple(scenery + negatives), sun_castshadow=sunny, sun_specular=d.u(r.sun_specular),
        fill=(fill_dir, fill), shadow_size=int(r.shadow_size), record=record)
    return Scene(appearance, sized, dressing)


def scene_from_config(config: Any, layout: Layout, run_seed: int) -> Scene:
    """The sim profile's ``randomisation:`` entry → the drawn scene. ``config`` is a mapping: ``seed``
    (an integer, or null/absent for the run's seed) and ``ranges`` (:meth:`RandomisationRanges.from_dict`
    entries). One-line ValueErrors name the bad value."""
    if not isinstance(config, dict):
        raise ValueError(f"sim profile: randomisation must be a mapping (seed, ranges), got {config!r}")
    unknown = set(config) - {"seed", "ranges"}
    if unknown:
        raise ValueError(f"sim profile: randomisation: unknown {sorted(unknown)} (allowed: seed, ranges)")
    seed = config.get("seed")
    if seed is None:
        seed = run_seed
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"sim profile: randomisation seed must be an integer ≥ 0 or null, got {seed!r}")
    ranges = RandomisationRanges.from_dict(config.get("ranges") or {})
    return draw_scene(layout, seed, ranges)


@lru_cache(maxsize=32)
def _load_background(path: str) -> np.ndarray:
    """A background photo as RGB uint8, its long side at most 1600 px (decoded once, kept for reuse)."""
    import cv2

    bgr = cv2.imread(path, cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError(f"--backgrounds: cannot read {path}")
    scale = 1600.0 / max(bgr.shape[:2])
    if scale < 1.0:
        bgr = cv2.resize(bgr, (round(bgr.shape[1] * scale), round(bgr.shape[0] * scale)), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(bgr[..., ::-1])


def photometric_pipeline(r: RandomisationRanges):
    """The albumentations pipeline of the photometric ranges (pixel-level transforms only)."""
    # albumentations asks PyPI for a newer version when first imported (a 2 s timeout): nothing is
    # fetched here
    os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")
    import albumentations as A

    return A.Compose([
        A.RandomShadow(shadow_roi=(0.0, 0.0, 1.0, 1.0), num_shadows_limit=tuple(r.shadows), shadow_dimension=5,
                       shadow_intensity_range=r.shadow_intensity, p=r.p_shadow),
        A.RandomSunFlare(flare_roi=(0.0, 0.0, 1.0, 0.5), src_radius=int(r.sun_flare_radius),
                         num_flare_circles_range=tuple(r.sun_flare_circles), p=r.p_sun_flare),
        A.RandomBrightnessContrast(brightness_limit=r.brightness, contrast_limit=r.contrast, p=r.p_exposure),
        A.RandomGamma(gamma_limit=r.gamma, p=r.p_gamma),
        A.PlanckianJitter(mode="blackbody", temperature_limit=tuple(r.white_balance), p=r.p_white_balance),
        A.HueSaturationValue(hue_shift_limit=r.hue_shift, sat_shift_limit=r.saturation_shift, val_shift_limit=(0, 0),
                             p=r.p_hue),
        A.MotionBlur(blur_limit=tuple(r.motion_blur), p=r.p_motion_blur),
        A.GaussianBlur(blur_limit=0, sigma_limit=r.defocus, p=r.p_defocus),
        A.ISONoise(color_shift=r.iso_colour_shift, intensity=r.iso_intensity, p=r.p_iso_noise),
        A.GaussNoise(std_range=r.noise_std, p=r.p_gauss_noise),
        A.ImageCompression(quality_range=tuple(r.jpeg_quality), p=r.p_jpeg),
    ], seed=0, save_applied_params=True)


def frame_seed(layout_seed: int, view: int) -> int:
    """The seed of the image randomisation of view ``view`` of the canopy with ``layout_seed``."""
    return int(np.random.SeedSequence([int(layout_seed), int(view), _IMAGE_SALT]).generate_state(1, dtype=np.uint32)[0])


class ImageRandomiser:
    """The image part (module doc) with ``ranges`` and the ``backgrounds`` photos: call it on a
    rendered frame (RGB uint8 H×W×3 and its unclipped depth, m) with the frame's seed to get the
    randomised RGB and a record of what was applied (JSON values)."""

    def __init__(self, ranges: RandomisationRanges | None = None, backgrounds: Sequence[Path] = ()) -> None:
        self.ranges = ranges or RandomisationRanges()
        self.backgrounds = [Path(p) for p in backgrounds]
        self._pipeline = photometric_pipeline(self.ranges)

    def __call__(self, rgb: np.ndarray, depth: np.ndarray | None, seed: int) -> tuple[np.ndarray, dict[str, Any]]:
        rng = np.random.default_rng([int(seed), _IMAGE_SALT])
        r, record = self.ranges, {}
        out = rgb
        if self.backgrounds and depth is not None and rng.random() < r.background_share:
            out, record["background"] = self._paste(out, depth, rng)
        # albumentations 2.0's Compose.set_random_seed gives every transform the same seed, so each
        # would draw the same number to decide whether it applies: each gets its own
        self._pipeline.set_random_seed(int(rng.integers(2**31)))
        for transform in self._pipeline.transforms:
            transform.set_random_seed(int(rng.integers(2**31)))
        result = self._pipeline(image=np.ascontiguousarray(out))
        record["photometric"] = {name: _scalars(params) for name, params in result["applied_transforms"]}
        return result["image"], record

    def _paste(self, rgb: np.ndarray, depth: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, dict[str, Any]]:
        """A background photo behind what is nearer than a drawn depth, the edges feathered."""
        import cv2

        r = self.ranges
        path = self.backgrounds[int(rng.integers(len(self.backgrounds)))]
        photo = _load_background(str(path))
        h, w = rgb.shape[:2]
        zoom = float(rng.uniform(*r.background_zoom))
        scale = zoom * max(h / photo.shape[0], w / photo.shape[1])
        size = (max(w, math.ceil(photo.shape[1] * scale)), max(h, math.ceil(photo.shape[0] * scale)))
        big = cv2.resize(photo, size, interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
        x0, y0 = int(rng.integers(size[0] - w + 1)), int(rng.integers(size[1] - h + 1))
        crop = big[y0:y0 + h, x0:x0 + w]
        if rng.random() < r.background_mirror_share:
            crop = crop[:, ::-1]
        gain = float(rng.uniform(*r.background_gain))
        beyond = float(rng.uniform(*r.background_depth))
        sigma = float(rng.uniform(*r.background_feather))
        alpha = cv2.GaussianBlur((depth > beyond).astype(np.float32), (0, 0), sigma)[..., None]
        mixed = rgb.astype(np.float32) * (1.0 - alpha) + np.clip(crop.astype(np.float32) * gain, 0, 255) * alpha
        record = {"file": path.name, "beyond_m": round(beyond, 3), "feather_px": round(sigma, 2),
                  "zoom": round(zoom, 3), "gain": round(gain, 3), "share": round(float(alpha.mean()), 4)}
        return np.clip(mixed + 0.5, 0, 255).astype(np.uint8), record


def _scalars(params: dict[str, Any]) -> dict[str, Any]:
    """The scalar parameters of one applied albumentations transform, rounded (arrays and shapes left out)."""
    out = {}
    for key, value in params.items():
        if key == "shape" or isinstance(value, np.ndarray):
            continue
        if isinstance(value, (float, np.floating)):
            out[key] = round(float(value), 4)
        elif isinstance(value, (int, np.integer, str, bool)):
            out[key] = value.item() if isinstance(value, np.generic) else value
    return out
