"""A scripted scene for the mock profile: spherical fruits and leaf rectangles, rendered by ray casting.

It stands in for the world in unit and scenario tests: a pinhole camera renders instance ids and
depth in numpy (no MuJoCo), fruits are held on the tree until pulled, and per-fruit detection
dropouts are scripted by detection-call index, so persistence (hold, abort) is exercised exactly.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

BIN_CENTRE = np.array([0.0, -0.45, 0.30])
BIN_HALF_SIZE = np.array([0.15, 0.15, 0.20])


@dataclass
class MockFruit:
    """An orange: a sphere of ``radius`` at ``centre`` (base frame, m)."""

    id: int
    centre: np.ndarray
    radius: float = 0.04
    attached: bool = True
    in_bin: bool = False
    held: bool = False

    def harvest_point(self) -> np.ndarray:
        """The annotated harvest point: the body point facing the base, on the horizontal radial line."""
        radial = np.array([self.centre[0], self.centre[1], 0.0])
        norm = np.linalg.norm(radial)
        direction = radial / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])
        return self.centre - self.radius * direction


@dataclass
class MockLeaf:
    """A leaf: a rectangle in the plane x = ``centre[0]``, ``size`` = (width along y, height along z)."""

    centre: np.ndarray
    size: tuple[float, float]


@dataclass
class MockScene:
    """Fruits, leaves, the bin and the scripted detection dropouts.

    ``dropouts[fruit_id]`` lists detection-call indices (0-based, counting every Detect) at which the
    mock detector misses that fruit.
    """

    fruits: list[MockFruit]
    leaves: list[MockLeaf] = field(default_factory=list)
    dropouts: dict[int, set[int]] = field(default_factory=dict)
    detect_calls: int = 0
    #: the bin's centre (base frame, m); a fruit released within BIN_HALF_SIZE (z: + 5 cm) of it is binned
    bin_centre: np.ndarray = field(default_factory=lambda: BIN_CENTRE.copy())

    @classmethod
    def from_config(cls, config: dict[str, Any]) -> "MockScene":
        """Build from a profile's ``scene`` mapping (see trees/profiles/mock.yaml)."""
        fruits = [MockFruit(int(f["id"]), np.asarray(f["centre"], float), float(f.get("radius", 0.04)))
                  for f in config.get("fruits", [])]
        leaves = [MockLeaf(np.asarray(l["centre"], float), tuple(l["size"])) for l in config.get("leaves", [])]
        dropouts = {int(k): set(int(i) for i in v) for k, v in (config.get("dropouts") or {}).items()}
        bin_centre = np.asarray(config.get("bin_centre", BIN_CENTRE), float)
        return cls(fruits=fruits, leaves=leaves, dropouts=dropouts, bin_centre=bin_centre)

    def fruit(self, fruit_id: int) -> MockFruit:
        return next(f for f in self.fruits if f.id == fruit_id)

    def on_tree(self) -> list[MockFruit]:
        """Fruits still hanging (neither held, dropped nor binned)."""
        return [f for f in self.fruits if f.attached]

    def render(self, T_BC: np.ndarray, K: np.ndarray, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ray-cast the scene from camera pose ``T_BC``: (rgb uint8, depth float32 m, instance ids int32).

        Instance id −1 = no fruit (leaf or background); depth 0 = nothing within range.
        """
        h, w = shape
        vs, us = np.mgrid[0:h, 0:w]
        rays_c = np.stack([(us - K[0, 2]) / K[0, 0], (vs - K[1, 2]) / K[1, 1], np.ones((h, w))], axis=-1)
        R, o = T_BC[:3, :3], T_BC[:3, 3]
        rays_b = rays_c @ R.T  # not normalised: t along it is the camera-frame depth z
        depth = np.full((h, w), np.inf)
        ids = np.full((h, w), -1, np.int32)
        rgb = np.zeros((h, w, 3), np.uint8)
        rgb[:] = (150, 170, 190)
        for fruit in self.fruits:
            if fruit.in_bin:
                continue
            oc = o - fruit.centre
            a = np.einsum("ijk,ijk->ij", rays_b, rays_b)
            b = 2.0 * rays_b @ oc
            c = oc @ oc - fruit.radius ** 2
            disc = b * b - 4 * a * c
            hit = disc >= 0
            t = np.where(hit, (-b - np.sqrt(np.where(hit, disc, 0.0))) / (2 * a), np.inf)
            closer = hit & (t > 0) & (t < depth)
            depth[closer] = t[closer]
            ids[closer] = fruit.id
            rgb[closer] = (240, 140, 20)
        for leaf in self.leaves:
            dx = rays_b[..., 0]
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (leaf.centre[0] - o[0]) / dx
            p = o + t[..., None] * rays_b
            inside = (np.abs(p[..., 1] - leaf.centre[1]) <= leaf.size[0] / 2) & \
                     (np.abs(p[..., 2] - leaf.centre[2]) <= leaf.size[1] / 2)
            closer = inside & (t > 0) & (t < depth)
            depth[closer] = t[closer]
            ids[closer] = -1
            rgb[closer] = (40, 120, 40)
        depth[~np.isfinite(depth) | (depth < 0.07) | (depth > 1.5)] = 0.0
        return rgb, depth.astype(np.float32), ids
