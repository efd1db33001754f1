"""The ranges of render-frames' domain randomisation, aimed at real orchard photos (docs/design.md
§12): every range in one place, :class:`RandomisationRanges`, recorded whole in the frames' metadata.

Two parts draw from them, each a function of the seeds it is given and each in its own module:

- the **scene** (:func:`~.scene_draw.draw_scene`, once per canopy): textures and colours of leaves,
  bark, ground and fruit, fruit sizes and shapes, the sun, fill light, headlight and sky,
  render-only scenery outside the arm's workspace and unlabelled hard negatives among the leaves;
- the **image** (:class:`~.image_randomiser.ImageRandomiser`, once per frame): an optional real
  background photo beyond a depth, then albumentations' photometric transforms (pixels only).

This module is the ranges alone — their defaults, :meth:`RandomisationRanges.from_dict` (a sim
profile's or a caller's partial ranges, checked, with one-line ValueErrors) and
:meth:`RandomisationRanges.as_dict` (the JSON record that ``from_dict`` reads back) — so that both
parts, the sim profile and render-frames share one definition, and the ranges can be read, checked
and recorded without the drawing code.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

import numpy as np

Range = tuple[float, float]
Count = tuple[int, int]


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
