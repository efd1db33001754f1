"""Render-only dressing of the simulated canopy: procedural textures, materials, light settings and
extra geoms that make a frame look like an orchard photo (docs/design.md §12, render-frames).

A :class:`SceneDressing` is plain data drawn by :func:`~.scene_draw.draw_scene`; :meth:`SceneDressing.apply`
writes it into the :class:`mujoco.MjSpec` of a :class:`~.assembly.CanopyModel` before it is compiled.
It never changes the physics: the extra geoms hang on one static body added after every other body
(so no body, joint or geom of the canopy changes its id), collide with nothing (contype and
conaffinity 0) and weigh nothing; materials, textures, lights and the visual settings are the
renderer's alone. The physics floor is only made invisible (its alpha 0), a render-only ground of the
same look reaching the horizon drawn in its place.

The textures are small numpy images (no files, nothing downloaded):

- :func:`fruit_texture`: a cube map (six faces stacked, MuJoCo's face order and orientation, so the
  colour is a function of the direction from the fruit's centre and has no seams): a ground colour,
  an optional blush over a cap of the surface with a soft edge and meridional stripes (the streaks
  of a red apple), lenticels, dirt, a darker stem cavity and calyx;
- :func:`leaf_texture`, :func:`bark_texture`: grey levels (0.6–1.0) that the geom's own colour
  multiplies: veins and a midrib, furrows;
- :func:`ground_texture`: a colour image of grass and soil;
- :func:`mottle_texture`: a grey-level cube map for the foliage blobs of the background trees.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: the name prefix of every dressing geom, texture and material
PREFIX = "dr_"
#: the static body holding the dressing geoms (added last: the canopy's ids stay as they are)
SCENERY_BODY = f"{PREFIX}scenery"


def cube_directions(n: int) -> np.ndarray:
    """Unit directions (6, n, n, 3) of the texels of an n×n cube map in MuJoCo's layout: faces +x, −x,
    +y, −y, +z, −z stacked top to bottom, each face's column u and row v as MuJoCo samples them."""
    t = (np.arange(n, dtype=np.float32) + 0.5) / n * 2.0 - 1.0
    u, v = np.meshgrid(t, t)          # u: column, v: row, both in (−1, 1)
    one = np.ones_like(u)
    faces = [
        (one, -v, -u),    # +x
        (-one, -v, u),    # −x
        (u, one, v),      # +y
        (u, -one, -v),    # −y
        (u, -v, one),     # +z
        (-u, -v, -one),   # −z
    ]
    d = np.stack([np.stack(f, -1) for f in faces], 0)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def wave_noise(points: np.ndarray, rng: np.random.Generator, frequency: float, waves: int = 16) -> np.ndarray:
    """A smooth random field at ``points`` (…, 3): a sum of ``waves`` plane waves of about
    ``frequency`` radians per unit in random directions, scaled to a standard deviation of about 1.
    Continuous everywhere (no seams between cube faces)."""
    directions = rng.normal(size=(waves, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    k = frequency * rng.uniform(0.7, 1.3, size=waves)
    phase = rng.uniform(0.0, 2.0 * np.pi, size=waves)
    field_ = np.sin(points @ (directions * k[:, None]).T.astype(np.float32) + phase.astype(np.float32))
    return field_.sum(-1) * np.float32(np.sqrt(2.0 / waves))


def hsv_to_rgb(h: np.ndarray, s: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectorised HSV → RGB (all 0–1; hue wraps), shape (…, 3)."""
    h = np.mod(h, 1.0) * 6.0
    s, v = np.clip(s, 0.0, 1.0), np.clip(v, 0.0, 1.0)
    i = np.floor(h).astype(int) % 6
    f = h - np.floor(h)
    p, q, t = v * (1 - s), v * (1 - s * f), v * (1 - s * (1 - f))
    choices = [np.stack(c, -1) for c in ((v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q))]
    out = np.zeros(h.shape + (3,), np.float32)
    for k, c in enumerate(choices):
        out[i == k] = c[i == k]
    return out


def _smoothstep(a: float, b: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - a) / (b - a), 0.0, 1.0)
    return t * t * (3 - 2 * t)


def _to_uint8(rgb: np.ndarray) -> np.ndarray:
    return np.clip(rgb * 255.0 + 0.5, 0, 255).astype(np.uint8)


@dataclass(frozen=True)
class FruitLook:
    """One fruit's peel, drawn by :func:`~.scene_draw.draw_scene`: HSV colours, the blush (None for
    none: its colour, the fraction of the surface it covers, the direction of its centre and the
    strength of its stripes), lenticels (density 0–1), dirt (fraction of the surface) and the
    material's specular and shininess."""

    ground: tuple[float, float, float]
    blush: tuple[float, float, float] | None
    blush_cover: float
    blush_axis: tuple[float, float, float]
    stripes: float
    lenticels: float
    dirt: float
    dimples: float
    specular: float
    shininess: float


def fruit_texture(look: FruitLook, n: int, rng: np.random.Generator) -> np.ndarray:
    """The peel of ``look`` as a cube map, uint8 (6n, n, 3) (see the module doc)."""
    d = cube_directions(n)
    h, s, v = (np.full(d.shape[:-1], c, np.float32) for c in look.ground)
    v = v * (1.0 + 0.06 * wave_noise(d, rng, 4.0))
    if look.dimples > 0:   # the pitted peel of a citrus
        v = v * (1.0 + 0.05 * look.dimples * wave_noise(d, rng, 60.0, waves=24))
    rgb = hsv_to_rgb(h, s, v)
    if look.blush is not None and look.blush_cover > 0:
        axis = np.asarray(look.blush_axis, np.float32)
        t = d @ axis + 0.35 * wave_noise(d, rng, 3.0)
        edge = 1.0 - 2.0 * look.blush_cover      # a cap t > edge covers blush_cover of a sphere
        w = _smoothstep(edge - 0.3, edge + 0.3, t)
        if look.stripes > 0:
            azimuth = np.arctan2(d[..., 1], d[..., 0])
            streak = 0.5 + 0.5 * np.sin(azimuth * rng.uniform(18, 34) + 2.5 * wave_noise(d, rng, 5.0))
            w = w * (1.0 - look.stripes * (1.0 - streak) * (1.0 - w))
        bh, bs, bv = look.blush
        blush = hsv_to_rgb(np.full_like(h, bh), np.full_like(s, bs), bv * (1.0 + 0.08 * wave_noise(d, rng, 8.0)))
        rgb = rgb * (1.0 - w[..., None]) + blush * w[..., None]
    # the stem cavity (+z, where the stem is) and the calyx (−z) are darker and greener
    cavity = np.maximum(_smoothstep(0.90, 0.99, d[..., 2]), _smoothstep(0.93, 0.995, -d[..., 2]))
    rgb = rgb * (1.0 - 0.45 * cavity[..., None]) + np.float32([0.18, 0.2, 0.06]) * 0.45 * cavity[..., None]
    if look.lenticels > 0:
        dots = rng.random(d.shape[:-1]) < 0.04 * look.lenticels
        rgb[dots] = rgb[dots] * 0.5 + np.float32([0.85, 0.8, 0.55]) * 0.5
    if look.dirt > 0:
        grime = wave_noise(d, rng, 9.0)
        patch = grime > np.quantile(grime, 1.0 - look.dirt)
        rgb[patch] = rgb[patch] * 0.45 + np.float32([0.28, 0.22, 0.14]) * 0.55
    return _to_uint8(rgb.reshape(6 * n, n, 3))


def leaf_texture(n: int, veins: float, rng: np.random.Generator) -> np.ndarray:
    """A leaf blade's grey levels, uint8 (n, n, 3): rows run along the blade (MuJoCo maps a 2D
    texture over the geom's x–y extent, rows along x), a light midrib and side veins of contrast
    ``veins``, darker edges, mottling."""
    t = (np.arange(n, dtype=np.float32) + 0.5) / n * 2.0 - 1.0
    along, across = np.meshgrid(t, t, indexing="ij")
    points = np.stack([along, across, np.zeros_like(along)], -1)
    g = 0.86 + 0.05 * wave_noise(points, rng, 6.0) - 0.14 * across ** 2
    midrib = np.exp(-(across / 0.05) ** 2)
    angle = rng.uniform(0.6, 1.1)
    side = np.abs(np.sin((along - np.abs(across) * angle) * rng.uniform(14, 22) + rng.uniform(0, 6.3)))
    side_veins = np.exp(-((1.0 - side) / 0.08) ** 2) * (np.abs(across) > 0.05)
    g = g + veins * (0.14 * midrib + 0.07 * side_veins)
    return _to_uint8(np.repeat(np.clip(g, 0.0, 1.0)[..., None], 3, -1))


def bark_texture(n: int, contrast: float, rng: np.random.Generator) -> np.ndarray:
    """Bark's grey levels, uint8 (n, n, 3): furrows of ``contrast`` (a 2D texture on a capsule is
    constant along its axis, so the pattern becomes furrows along the branch) and lichen-light spots."""
    t = (np.arange(n, dtype=np.float32) + 0.5) / n * 2.0 - 1.0
    a, b = np.meshgrid(t, t, indexing="ij")
    points = np.stack([a, b, np.zeros_like(a)], -1)
    furrows = np.abs(wave_noise(points, rng, 14.0))
    g = 1.0 - contrast * np.clip(furrows, 0.0, 1.5) / 1.5 + 0.04 * wave_noise(points, rng, 40.0)
    return _to_uint8(np.repeat(np.clip(g, 0.0, 1.0)[..., None], 3, -1))


def ground_texture(n: int, grass: float, grass_hsv: tuple[float, float, float], soil_hsv: tuple[float, float, float],
                   rng: np.random.Generator) -> np.ndarray:
    """Ground colours, uint8 (n, n, 3): patches of grass (a ``grass`` share of the surface) on soil,
    both speckled. The texture tiles (its noise is periodic over the image)."""
    t = np.arange(n, dtype=np.float32) / n * 2.0 * np.pi
    a, b = np.meshgrid(t, t, indexing="ij")
    # integer frequencies on a torus keep the tile seamless
    periodic = sum(rng.uniform(0.5, 1.0) * np.sin(k1 * a + k2 * b + rng.uniform(0, 6.3))
                   for k1, k2 in rng.integers(-6, 7, size=(10, 2)))
    patches = periodic > np.quantile(periodic, 1.0 - grass) if grass > 0 else np.zeros_like(a, bool)
    speckle = rng.normal(0.0, 1.0, size=a.shape).astype(np.float32)
    hsv = np.where(patches[..., None], np.float32(grass_hsv), np.float32(soil_hsv))
    value = hsv[..., 2] * (1.0 + 0.18 * speckle)
    rgb = hsv_to_rgb(hsv[..., 0] + 0.02 * speckle, hsv[..., 1], value)
    return _to_uint8(rgb)


def mottle_texture(n: int, contrast: float, rng: np.random.Generator) -> np.ndarray:
    """Grey-level cube map (6n, n, 3) of a foliage blob seen from afar: leaves as light and dark spots."""
    d = cube_directions(n)
    g = 0.8 + contrast * 0.2 * (wave_noise(d, rng, 40.0, waves=32) + 0.5 * wave_noise(d, rng, 8.0))
    return _to_uint8(np.repeat(np.clip(g, 0.0, 1.0)[..., None], 3, -1).reshape(6 * n, n, 3))


@dataclass(frozen=True)
class DressingTexture:
    """A texture to register: ``kind`` ``"2d"`` or ``"cube"``, its uint8 pixels (H×W×3; a cube map's
    six faces stacked, H = 6W)."""

    name: str
    kind: str
    pixels: np.ndarray = field(repr=False, compare=False)


@dataclass(frozen=True)
class DressingMaterial:
    """A material: its texture (a :class:`DressingTexture` name), specular, shininess, and how the
    texture repeats (``texuniform``: per metre rather than over the object)."""

    name: str
    texture: str
    specular: float = 0.1
    shininess: float = 0.3
    texrepeat: tuple[float, float] = (1.0, 1.0)
    texuniform: bool = False


@dataclass(frozen=True)
class DressingGeom:
    """A render-only geom on the scenery body: MuJoCo type name (``sphere``, ``ellipsoid``, ``capsule``,
    ``cylinder``, ``box``, ``plane``), size, position and orientation (or ``fromto`` for a capsule or
    cylinder), colour, material, and whether it casts a shadow (far scenery does not: the shadow
    pass costs rendering time)."""

    name: str
    type: str
    size: tuple[float, ...]
    rgba: tuple[float, float, float, float]
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    fromto: tuple[float, ...] | None = None
    material: str | None = None
    castshadow: bool = True


@dataclass(frozen=True)
class SceneDressing:
    """Everything render-frames' randomisation adds to a canopy's model (see the module doc).

    ``geom_materials``: canopy geom name → (material, rgba or None to keep the geom's colour);
    ``sun_castshadow``/``sun_specular``: the sun's; ``fill``: a second directional light from the
    sky without shadows (direction, diffuse) or None; ``shadow_size``: the shadow map's texels;
    ``zfar``: the GL far plane (m; the canopy's is 4 m — the horizon lies beyond); ``record``: what
    was drawn, in a few JSON values (the frames' metadata)."""

    textures: tuple[DressingTexture, ...] = ()
    materials: tuple[DressingMaterial, ...] = ()
    geom_materials: dict[str, tuple[str, tuple[float, float, float, float] | None]] = field(default_factory=dict)
    geoms: tuple[DressingGeom, ...] = ()
    sun_castshadow: bool = False
    sun_specular: float = 0.1
    fill: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    shadow_size: int = 2048
    zfar: float = 10.0
    hide_floor: bool = True
    record: dict[str, Any] = field(default_factory=dict)

    def apply(self, spec) -> None:
        """Write the dressing into ``spec`` (a canopy's :class:`mujoco.MjSpec`, before compiling)."""
        import mujoco

        kinds = {"2d": mujoco.mjtTexture.mjTEXTURE_2D, "cube": mujoco.mjtTexture.mjTEXTURE_CUBE}
        for tex in self.textures:
            h, w = tex.pixels.shape[:2]
            t = spec.add_texture(name=tex.name, type=kinds[tex.kind], width=int(w), height=int(h), nchannel=3)
            t.data = np.ascontiguousarray(tex.pixels, dtype=np.uint8).tobytes()
        for mat in self.materials:
            m = spec.add_material(name=mat.name)
            m.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = mat.texture
            m.specular, m.shininess = float(mat.specular), float(mat.shininess)
            m.texrepeat = list(mat.texrepeat)
            m.texuniform = bool(mat.texuniform)
        for geom_name, (material, rgba) in self.geom_materials.items():
            g = spec.geom(geom_name)
            g.material = material
            if rgba is not None:
                g.rgba = list(rgba)
        if self.hide_floor:
            spec.geom("floor").rgba = [0.0, 0.0, 0.0, 0.0]   # alpha 0: not drawn; it still collides
        sun = spec.light("sun")
        sun.castshadow = bool(self.sun_castshadow)
        sun.specular = [float(self.sun_specular)] * 3
        if self.fill is not None:
            direction, diffuse = self.fill
            spec.worldbody.add_light(name=f"{PREFIX}fill", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                                     pos=[0.0, 0.0, 3.0], dir=list(direction), diffuse=list(diffuse),
                                     specular=[0.0, 0.0, 0.0], castshadow=False)
        spec.visual.quality.shadowsize = int(self.shadow_size)
        spec.visual.map.zfar = float(self.zfar) / spec.stat.extent
        body = spec.worldbody.add_body(name=SCENERY_BODY)
        types = {"sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID,
                 "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE, "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
                 "box": mujoco.mjtGeom.mjGEOM_BOX, "plane": mujoco.mjtGeom.mjGEOM_PLANE}
        for g in self.geoms:
            kw: dict[str, Any] = dict(name=g.name, type=types[g.type], size=list(g.size) + [0.0] * (3 - len(g.size)),
                                      rgba=list(g.rgba), contype=0, conaffinity=0, density=0.0, group=0)
            if g.fromto is not None:
                kw["fromto"] = list(g.fromto)
            else:
                kw["pos"], kw["quat"] = list(g.pos), list(g.quat)
            if g.material is not None:
                kw["material"] = g.material
            geom = body.add_geom(**kw)
            geom.castshadow = bool(g.castshadow)


def rgba_of_hsv(h: float, s: float, v: float, alpha: float = 1.0) -> tuple[float, float, float, float]:
    """One HSV colour (hue wraps; s, v clipped to 0–1) as RGBA."""
    r, g, b = colorsys.hsv_to_rgb(h % 1.0, min(max(s, 0.0), 1.0), min(max(v, 0.0), 1.0))
    return (float(r), float(g), float(b), float(alpha))
