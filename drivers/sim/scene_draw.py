"""The scene part of render-frames' domain randomisation (docs/design.md §12): :func:`draw_scene`
draws one canopy's look from :class:`~.randomisation.RandomisationRanges`, once per canopy, a
function of its seed (same seed, same scene).

What it draws: leaf, bark, ground and fruit textures and colours (red, green, yellow, orange and
bicoloured fruit: blush, stripes, lenticels, dirt, a specular peel), fruit sizes and shapes; the sun
(direction with backlight, strength, hard shadows or an overcast sky), a fill light from the sky, the
camera headlight; the sky; render-only scenery outside the arm's workspace (a ground reaching the
horizon, trellis posts and wires behind the tree, a row of background trees with distant fruit) and
unlabelled hard negatives among the leaves (round grey or brown objects, clusters of leaves, flat
fruit-coloured patches, and sunlit yellowish leaves among the canopy's own). The result, a
:class:`Scene`, is a :class:`~.appearance.Appearance` (the colours and lights the canopy model
already takes), the layout with the drawn sizes (:func:`~.appearance.randomised_layout`) and a
:class:`~.dressing.SceneDressing` (the rest); the physics is the canopy's own (:mod:`.dressing`).
:func:`scene_from_config` is the sim profile's ``randomisation:`` entry (:mod:`.profile`).

Hard negatives are placed clear of every fruit, of its approach line from the base and of the home
camera's line of sight to it, so they do not change which fruits are occluded, nor stand where the
hand goes; like all the dressing they collide with nothing.

The per-frame image part is :mod:`.image_randomiser`; the ranges, their parsing and their record are
:mod:`.randomisation`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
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
from .randomisation import Count, RandomisationRanges

HSV = tuple[float, float, float]

_SCENE_SALT = 0x5CE4E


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
