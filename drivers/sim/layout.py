"""A layout of the simulated canopy as plain data: the fruits, leaves, branches and trunk, and their geometry.

A *layout* is one arrangement of the fruits on the artificial tree (paper §IV-A: "we rehang the fruits
between layouts to vary occlusion and reach"): frozen dataclasses of tuples, base frame B, metres.
:mod:`.generator` draws one from a seed, :mod:`.presets` names the evaluation layouts, and the MuJoCo
world (:mod:`.assembly`) is built from one; nothing here imports MuJoCo. The vector helpers below are
the ones the generator places leaves with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

Vec3 = tuple[float, float, float]


def vec3(p: ArrayLike) -> Vec3:
    """``p`` (any 3-vector) as the plain float triple the frozen dataclasses hold."""
    a = np.asarray(p, dtype=float).reshape(3)
    return (float(a[0]), float(a[1]), float(a[2]))


@dataclass(frozen=True)
class FruitSpec:
    """One orange: a sphere of ``radius`` at ``centre`` hanging by a stem from ``stem_anchor``.

    ``stem_anchor`` is the attachment point on the branch (its underside), above the fruit; the
    "magnet" (a weld in MuJoCo) holds the fruit there until the force on it exceeds ``pull_force`` (N).
    """

    id: int
    centre: Vec3
    radius: float
    stem_anchor: Vec3
    pull_force: float = 5.0


@dataclass(frozen=True)
class LeafSpec:
    """A leaf: a thin elliptical blade on a spring hinge.

    ``size`` = (length, width, thickness) of the blade (m). The blade's base sits on the hinge at
    ``hinge_pos``, its width lies along the unit ``hinge_axis`` (so the blade flaps about its base), and
    its length points along the *blade direction* d(θ) = Rot(hinge_axis, θ)·d₀, where d₀ is the unit
    projection of −z (down) onto the plane ⊥ ``hinge_axis`` (or −x when the axis is within 8° of
    vertical). At rest θ = ``rest_angle``; the hinge spring (``stiffness`` N·m/rad, ``damping``
    N·m·s/rad, spring reference = ``rest_angle``) pulls the blade back there after a push. The world
    adds a second spring hinge at the base, about the blade normal (rest 0, same stiffness and
    damping), so a pushed blade can also swing sideways in its own plane.
    """

    hinge_pos: Vec3
    hinge_axis: Vec3
    rest_angle: float
    size: Vec3
    stiffness: float = 0.03
    damping: float = 5e-4

    def reference_direction(self) -> np.ndarray:
        """d₀: the blade direction at θ = 0 (see the class docstring)."""
        return reference_direction(np.asarray(self.hinge_axis, float))

    def blade_direction(self, angle: float | None = None) -> np.ndarray:
        """d(θ), unit, base frame; θ defaults to the rest angle."""
        a = np.asarray(self.hinge_axis, float)
        theta = self.rest_angle if angle is None else angle
        return rotate(self.reference_direction(), a, theta)

    def rest_rotation(self) -> np.ndarray:
        """The leaf body's orientation at rest: columns (d, hinge axis, d × axis) = blade (length,
        width, normal)."""
        d = self.blade_direction()
        a = np.asarray(self.hinge_axis, float)
        return np.column_stack([d, a, np.cross(d, a)])

    def blade_centre(self) -> np.ndarray:
        """Centre of the blade at rest (half its length from the hinge along d)."""
        return np.asarray(self.hinge_pos, float) + 0.5 * self.size[0] * self.blade_direction()

    def sample_points(self, n_len: int = 7, n_wid: int = 5) -> np.ndarray:
        """Points covering the blade ellipse at rest (its outline and interior), k×3."""
        length, width, _ = self.size
        d = self.blade_direction()
        a = np.asarray(self.hinge_axis, float)
        centre = self.blade_centre()
        pts = []
        for s in np.linspace(-1.0, 1.0, n_len):
            half = math.sqrt(max(0.0, 1.0 - s * s))
            for t in np.linspace(-1.0, 1.0, n_wid):
                pts.append(centre + d * (0.5 * length * s) + a * (0.5 * width * half * t))
        return np.asarray(pts)


@dataclass(frozen=True)
class BranchSpec:
    """A static capsule from ``p0`` to ``p1`` (axis end points) of ``radius`` (branches and the trunk)."""

    p0: Vec3
    p1: Vec3
    radius: float


@dataclass(frozen=True)
class Layout:
    """One arrangement of the canopy: fruits (ids 0…n−1), leaves, branches and the trunk.

    ``name`` is the preset name or ``"seed-<n>"``; ``seed`` the generator seed it came from.
    """

    name: str
    seed: int
    fruits: tuple[FruitSpec, ...]
    leaves: tuple[LeafSpec, ...]
    branches: tuple[BranchSpec, ...]
    trunk: BranchSpec
    description: str = field(default="", compare=False)

    def fruit(self, fruit_id: int) -> FruitSpec:
        """The fruit with id ``fruit_id``; KeyError naming the ids there are."""
        for f in self.fruits:
            if f.id == fruit_id:
                return f
        raise KeyError(f"layout {self.name!r} has no fruit {fruit_id} (ids {[f.id for f in self.fruits]})")

    @property
    def fruit_ids(self) -> list[int]:
        """The fruit ids, in layout order."""
        return [f.id for f in self.fruits]


def unit(v: ArrayLike) -> np.ndarray:
    """``v`` scaled to unit length."""
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def rotate(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues: v rotated by ``angle`` about the unit ``axis``."""
    axis = unit(axis)
    c, s = math.cos(angle), math.sin(angle)
    return v * c + np.cross(axis, v) * s + axis * (axis @ v) * (1.0 - c)


def reference_direction(axis: np.ndarray) -> np.ndarray:
    """d₀ of :class:`LeafSpec`: the unit projection of −z onto the plane ⊥ ``axis`` (−x when the axis
    is within 8° of vertical)."""
    axis = unit(axis)
    if abs(axis[2]) > math.cos(math.radians(8.0)):
        down = np.array([-1.0, 0.0, 0.0])
    else:
        down = np.array([0.0, 0.0, -1.0])
    d0 = down - (down @ axis) * axis
    return unit(d0)


def signed_angle(a: np.ndarray, b: np.ndarray, axis: np.ndarray) -> float:
    """The angle (rad) that turns ``a`` onto ``b`` about ``axis`` (both ⊥ axis), in (−π, π]."""
    return math.atan2(float(np.cross(a, b) @ axis), float(a @ b))


def point_segment_distance(p: ArrayLike, a: ArrayLike, b: ArrayLike) -> float:
    """Distance from point ``p`` to the segment ``a``–``b``."""
    p, a, b = (np.asarray(x, float) for x in (p, a, b))
    ab = b - a
    t = np.clip((p - a) @ ab / max(ab @ ab, 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * ab)))


def segment_segment_distance(p0: ArrayLike, p1: ArrayLike, q0: ArrayLike, q1: ArrayLike) -> float:
    """Minimum distance between segments p0–p1 and q0–q1 (sampled-free closed form, clamped)."""
    p0, p1, q0, q1 = (np.asarray(x, float) for x in (p0, p1, q0, q1))
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = d1 @ d1, d2 @ d2, d2 @ r
    if a < 1e-12 and e < 1e-12:
        return float(np.linalg.norm(r))
    if a < 1e-12:
        s, t = 0.0, np.clip(f / e, 0, 1)
    else:
        c = d1 @ r
        if e < 1e-12:
            t, s = 0.0, np.clip(-c / a, 0, 1)
        else:
            b = d1 @ d2
            denom = a * e - b * b
            s = np.clip((b * f - c * e) / denom, 0, 1) if denom > 1e-12 else 0.0
            t = (b * s + f) / e
            if t < 0:
                t, s = 0.0, np.clip(-c / a, 0, 1)
            elif t > 1:
                t, s = 1.0, np.clip((b - c) / a, 0, 1)
    return float(np.linalg.norm((p0 + d1 * s) - (q0 + d2 * t)))


#: Blade material (kg/m² of a stiff plastic leaf), which sets a leaf's mass, and the damping ratio of its
#: hinges.
LEAF_AREAL_DENSITY = 1.2
LEAF_DAMPING_RATIO = 0.5


def leaf_mass(size: Vec3) -> float:
    """The blade's mass (kg) from its size, as the world builds it."""
    return float(LEAF_AREAL_DENSITY * math.pi / 4 * size[0] * size[1])


def leaf_damping(size: Vec3, stiffness: float) -> float:
    """Hinge damping for a damping ratio of :data:`LEAF_DAMPING_RATIO` with the blade's inertia about
    its base."""
    length, width, _ = size
    mass = LEAF_AREAL_DENSITY * math.pi / 4 * length * width
    inertia = mass * (length * length / 4 + length * length / 16)  # centre at L/2, + ellipse spread
    return float(2 * LEAF_DAMPING_RATIO * math.sqrt(stiffness * inertia))
