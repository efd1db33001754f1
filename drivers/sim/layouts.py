"""Layouts of the simulated canopy: where the oranges hang, the leaves, the branches and the trunk.

A *layout* is one arrangement of the fruits on the artificial tree (paper §IV-A: "we rehang the fruits
between layouts to vary occlusion and reach"). It is plain data (frozen dataclasses of tuples, base
frame B, metres), built by :func:`generate_layout` from a seed, or taken from the four named presets
(:data:`PRESETS`, :func:`preset`) that stand in for the paper's four evaluation layouts. The MuJoCo
world (:mod:`.world`) is assembled from a layout; nothing here imports MuJoCo.

The tree stands in front of the robot (+x): trunk at x ≈ 1.0 m, branches growing from it towards the
robot, oranges (r = 35–40 mm) hanging from the branches on a stem, centres 0.54–0.80 m from the
base axis, |y| ≤ 0.33 m, 0.30–0.72 m high, and only where the arm can reach the fruit
with the gripper approaching horizontally along the radial line from the base (checked with the
closed-form inverse kinematics :func:`arm_ik` below, derived from the URDF). Leaves are flaps on
spring hinges: *front* leaves are placed between a fruit and the observation ("home") camera to
occlude part of its outline (the generator's handle on the occlusion index φ of eq. 7), *decorative*
leaves hang off the branches without covering any fruit in the home view.

The four presets hold 5 + 6 + 7 + 7 = 25 fruits, one per harvesting case of the paper's protocol.

The same module holds the small amount of arm kinematics the generator and the world need without
Pinocchio (which the motion layer uses): the arm's geometry read from the URDF, closed-form FK/IK of
the 6-DOF arm (spherical wrist), and the home (observation) pose :data:`HOME_TCP_POSITION` /
:data:`HOME_TCP_ROTATION` from which :data:`harvest_bt.drivers.sim.world.HOME_Q` is solved.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from harvest_bt.motion.config import default_arm_yaml

DEFAULT_URDF = default_arm_yaml().parent / "harvest_arm.urdf"

Vec3 = tuple[float, float, float]

# ---------------------------------------------------------------------------------------------------
# Layout data
# ---------------------------------------------------------------------------------------------------


def _vec(p) -> Vec3:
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
        return _reference_direction(np.asarray(self.hinge_axis, float))

    def blade_direction(self, angle: float | None = None) -> np.ndarray:
        """d(θ), unit, base frame; θ defaults to the rest angle."""
        a = np.asarray(self.hinge_axis, float)
        theta = self.rest_angle if angle is None else angle
        return _rotate(self.reference_direction(), a, theta)

    def rest_rotation(self) -> np.ndarray:
        """The leaf body's orientation at rest: columns (d, hinge axis, d × axis) = blade (length,
        width, normal)."""
        d = self.blade_direction()
        a = np.asarray(self.hinge_axis, float)
        return np.column_stack([d, a, np.cross(d, a)])

    def blade_centre(self) -> np.ndarray:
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
        for f in self.fruits:
            if f.id == fruit_id:
                return f
        raise KeyError(f"layout {self.name!r} has no fruit {fruit_id} (ids {[f.id for f in self.fruits]})")

    @property
    def fruit_ids(self) -> list[int]:
        return [f.id for f in self.fruits]


# ---------------------------------------------------------------------------------------------------
# Small geometry helpers
# ---------------------------------------------------------------------------------------------------


def _unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def _rotate(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues: v rotated by ``angle`` about the unit ``axis``."""
    axis = _unit(axis)
    c, s = math.cos(angle), math.sin(angle)
    return v * c + np.cross(axis, v) * s + axis * (axis @ v) * (1.0 - c)


def _reference_direction(axis: np.ndarray) -> np.ndarray:
    axis = _unit(axis)
    if abs(axis[2]) > math.cos(math.radians(8.0)):
        down = np.array([-1.0, 0.0, 0.0])
    else:
        down = np.array([0.0, 0.0, -1.0])
    d0 = down - (down @ axis) * axis
    return _unit(d0)


def _signed_angle(a: np.ndarray, b: np.ndarray, axis: np.ndarray) -> float:
    return math.atan2(float(np.cross(a, b) @ axis), float(a @ b))


def point_segment_distance(p, a, b) -> float:
    """Distance from point ``p`` to the segment ``a``–``b``."""
    p, a, b = (np.asarray(x, float) for x in (p, a, b))
    ab = b - a
    t = np.clip((p - a) @ ab / max(ab @ ab, 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * ab)))


def segment_segment_distance(p0, p1, q0, q1) -> float:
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


# ---------------------------------------------------------------------------------------------------
# Arm kinematics without Pinocchio (closed form; the URDF supplies the numbers)
# ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ArmGeometry:
    """The harvest arm's kinematic numbers, read from the URDF.

    Structure (asserted when read): joint1 yaw (z) at the base, joint2/joint3 pitch (y), joint4 roll
    (z), joint5 pitch (y), joint6 roll (z); joints 4–6 form a spherical wrist centred at joint5.
    ``shoulder``: height of joint2 above the base; ``upper_arm``: joint2→joint3; ``forearm``:
    joint3→joint5; ``wrist_to_tcp``: joint5→tcp along the tool axis. ``T_EC``: the camera optical
    frame in the tcp frame (hand–eye calibration). ``lower``/``upper``: joint limits.
    """

    shoulder: float
    upper_arm: float
    forearm: float
    wrist_to_tcp: float
    T_EC: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    joint_names: tuple[str, ...]


def _rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


@lru_cache(maxsize=4)
def arm_geometry(urdf: str | Path | None = None) -> ArmGeometry:
    """Read :class:`ArmGeometry` from the URDF (default: the shipped ``harvest_arm.urdf``)."""
    root = ET.parse(str(urdf or DEFAULT_URDF)).getroot()
    joints = {j.get("name"): j for j in root.findall("joint")}

    def origin(name):
        o = joints[name].find("origin")
        xyz = np.array([float(v) for v in (o.get("xyz") or "0 0 0").split()])
        rpy = [float(v) for v in (o.get("rpy") or "0 0 0").split()]
        return xyz, rpy

    def axis(name):
        a = joints[name].find("axis")
        return tuple(float(v) for v in (a.get("xyz") if a is not None else "1 0 0").split())

    names = tuple(f"joint{i}" for i in range(1, 7))
    expected = [(0, 0, 1), (0, 1, 0), (0, 1, 0), (0, 0, 1), (0, 1, 0), (0, 0, 1)]
    for n, ax in zip(names, expected):
        if axis(n) != tuple(float(v) for v in ax):
            raise ValueError(f"{urdf or DEFAULT_URDF}: {n} axis {axis(n)} is not {ax}; closed-form IK assumes it")
        xyz, rpy = origin(n)
        if abs(xyz[0]) > 1e-9 or abs(xyz[1]) > 1e-9 or any(abs(v) > 1e-9 for v in rpy):
            raise ValueError(f"{urdf or DEFAULT_URDF}: {n} origin is not a pure z offset; closed-form IK assumes it")
    z = {n: origin(n)[0][2] for n in names}
    tcp_xyz, tcp_rpy = origin("tcp_joint")
    cam_xyz, cam_rpy = origin("camera_joint")
    T_EC = np.eye(4)
    T_EC[:3, :3] = _rpy_matrix(*cam_rpy)
    T_EC[:3, 3] = cam_xyz
    lower, upper = [], []
    for n in names:
        lim = joints[n].find("limit")
        lower.append(float(lim.get("lower")))
        upper.append(float(lim.get("upper")))
    return ArmGeometry(shoulder=z["joint1"] + z["joint2"], upper_arm=z["joint3"], forearm=z["joint4"] + z["joint5"],
                       wrist_to_tcp=z["joint6"] + tcp_xyz[2], T_EC=T_EC, lower=np.array(lower),
                       upper=np.array(upper), joint_names=names)


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def arm_fk(q: Sequence[float], geometry: ArmGeometry | None = None) -> np.ndarray:
    """Closed-form forward kinematics: the tcp pose T_BE (4×4) at joint angles ``q`` (6)."""
    g = geometry or arm_geometry()
    q = np.asarray(q, float)
    R3 = _rz(q[0]) @ _ry(q[1] + q[2])
    elbow = np.array([0.0, 0.0, g.shoulder]) + _rz(q[0]) @ _ry(q[1]) @ np.array([0.0, 0.0, g.upper_arm])
    wrist = elbow + R3 @ np.array([0.0, 0.0, g.forearm])
    R = R3 @ _rz(q[3]) @ _ry(q[4]) @ _rz(q[5])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = wrist + R[:, 2] * g.wrist_to_tcp
    return T


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def arm_ik_all(position, rotation, geometry: ArmGeometry | None = None, margin: float = 0.0) -> list[np.ndarray]:
    """Every closed-form IK solution (elbow up/down × wrist flip) within the joint limits shrunk by
    ``margin`` rad, for the tcp at ``position`` with orientation ``rotation`` (3×3, columns = tcp axes
    in B). Solutions with joint1 turned by π (reaching over the back) are not considered."""
    g = geometry or arm_geometry()
    p = np.asarray(position, float)
    R = np.asarray(rotation, float)
    w = p - g.wrist_to_tcp * R[:, 2]
    q1 = math.atan2(w[1], w[0]) if math.hypot(w[0], w[1]) > 1e-9 else 0.0
    rho = math.hypot(w[0], w[1])
    h = w[2] - g.shoulder
    a1, a2 = g.upper_arm, g.forearm
    c3 = (rho * rho + h * h - a1 * a1 - a2 * a2) / (2 * a1 * a2)
    if abs(c3) > 1.0:
        return []
    out = []
    for elbow in (1.0, -1.0):  # elbow up (q3 > 0) first
        q3 = elbow * math.acos(c3)
        q2 = math.atan2(rho, h) - math.atan2(a2 * math.sin(q3), a1 + a2 * math.cos(q3))
        R36 = (_rz(q1) @ _ry(q2 + q3)).T @ R
        s5 = math.hypot(R36[0, 2], R36[1, 2])
        c5 = R36[2, 2]
        if s5 < 1e-9:  # wrist singular: q4 + q6 fixed, share it as q4 = 0
            cands = [(0.0, 0.0 if c5 > 0 else math.pi, math.atan2(R36[1, 0], R36[0, 0]))]
        else:
            q5 = math.atan2(s5, c5)
            q4 = math.atan2(R36[1, 2], R36[0, 2])
            q6 = math.atan2(R36[2, 1], -R36[2, 0])
            cands = [(q4, q5, q6), (_wrap(q4 + math.pi), -q5, _wrap(q6 + math.pi))]
        for q4, q5, q6 in cands:
            q = np.array([q1, q2, q3, q4, q5, q6])
            if np.all(q >= g.lower + margin) and np.all(q <= g.upper - margin):
                out.append(q)
    return out


def arm_ik(position, rotation, geometry: ArmGeometry | None = None, q_ref=None, margin: float = 0.0):
    """The closed-form IK solution nearest ``q_ref`` (default: elbow up, smallest wrist motion), or
    None when the pose is out of reach or every solution breaks a joint limit (shrunk by ``margin``)."""
    sols = arm_ik_all(position, rotation, geometry, margin)
    if not sols:
        return None
    if q_ref is None:
        return sols[0] if sols[0][2] > 0 else min(sols, key=lambda q: -q[2])
    q_ref = np.asarray(q_ref, float)
    return min(sols, key=lambda q: float(np.sum((q - q_ref) ** 2)))


def approach_rotation(direction) -> np.ndarray:
    """The tcp orientation for a horizontal approach along ``direction`` (its xy part is used), fingers
    horizontal: z_E = approach, y_E = z_B × z_E (horizontal), x_E = y_E × z_E (pointing down). This is
    the orientation the arm reaches by pitching forward from its zero pose with joint4 = joint6 = 0;
    the wrist camera (on the −x_E side of the hand) then looks from above the gripper, image upright.
    It is :func:`harvest_bt.drivers.demonstrator.grasp_orientation` for a horizontal axis."""
    d = np.asarray(direction, float).copy()
    d[2] = 0.0
    z = _unit(d)
    y = np.cross([0.0, 0.0, 1.0], z)
    x = np.cross(y, z)
    return np.column_stack([x, y, z])


#: The home (observation) tcp position in B: in front of the base, looking at the tree.
HOME_TCP_POSITION = np.array([0.35, 0.0, 0.55])
#: The home tcp orientation: approach axis z_E = +x_B, fingers opening along ±y_B (horizontal),
#: x_E = −z_B (the only horizontal approach within the joint limits); the camera sits 5 cm above the
#: tcp, image upright. From (0.35, 0, 0.55) on the 0.35 m pedestal the wrist is bent (joint5 ≈ −1.0),
#: well away from the wrist singularity, and 24 of the 25 preset fruits are in view.
HOME_TCP_ROTATION = approach_rotation([1.0, 0.0, 0.0])


def home_tcp_pose() -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = HOME_TCP_ROTATION
    T[:3, 3] = HOME_TCP_POSITION
    return T


def home_camera_pose(geometry: ArmGeometry | None = None) -> np.ndarray:
    """T_BC of the optical frame at the home tcp pose (tcp pose times the URDF's hand–eye transform)."""
    g = geometry or arm_geometry()
    return home_tcp_pose() @ g.T_EC


def harvest_direction(centre, base_origin=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The horizontal unit vector from the fruit ``centre`` towards the base axis (the approach is its
    opposite)."""
    c = np.asarray(centre, float)
    b = np.asarray(base_origin, float)
    h = b - c
    h[2] = 0.0
    n = np.linalg.norm(h)
    return h / n if n > 1e-9 else np.array([-1.0, 0.0, 0.0])


#: Elevation of the annotated harvest point below the fruit's equator, away from the stem (rad).
HARVEST_POINT_ELEVATION = math.radians(15.0)


def harvest_point(centre, radius, stem_anchor, base_origin=(0.0, 0.0, 0.0),
                  elevation: float = HARVEST_POINT_ELEVATION) -> np.ndarray:
    """The annotated harvest point (see :func:`harvest_bt.drivers.sim.groundtruth.annotated_harvest_point`)."""
    c = np.asarray(centre, float)
    h = harvest_direction(c, base_origin)
    s = np.asarray(stem_anchor, float) - c
    ns = np.linalg.norm(s)
    s = s / ns if ns > 1e-9 else np.array([0.0, 0.0, 1.0])
    u = math.cos(elevation) * h - math.sin(elevation) * s
    return c + float(radius) * _unit(u)


def reachable(centre, radius, stem_anchor, geometry: ArmGeometry | None = None, margin: float = 0.05,
              max_wrist_reach: float = 0.72, pregrasp: float = 0.12) -> bool:
    """Whether the arm reaches the fruit with a horizontal radial approach: the tcp at the pre-grasp
    point (``pregrasp`` m before the harvest point), at the harvest point and at the centre, each
    within the joint limits shrunk by ``margin`` and with the wrist centre at most
    ``max_wrist_reach`` from the shoulder (clear of the stretched-arm singularity)."""
    g = geometry or arm_geometry()
    c = np.asarray(centre, float)
    hp = harvest_point(c, radius, stem_anchor)
    u = -harvest_direction(c)
    R = approach_rotation(u)
    shoulder = np.array([0.0, 0.0, g.shoulder])
    for p in (hp - pregrasp * u, hp, c):
        wrist = p - g.wrist_to_tcp * u
        if np.linalg.norm(wrist - shoulder) > max_wrist_reach:
            return False
        if arm_ik(p, R, g, margin=margin) is None:
            return False
    return True


# ---------------------------------------------------------------------------------------------------
# The home view (for placing leaves and checking visibility while generating)
# ---------------------------------------------------------------------------------------------------


class _View:
    """A pinhole view from the home camera pose: projection and a few visibility helpers."""

    def __init__(self, camera=None):
        if camera is None:
            from .render import CameraConfig  # plain dataclass; importing mujoco here is cheap

            camera = CameraConfig()
        self.K = np.asarray(camera.K, float)
        self.width, self.height = int(camera.width), int(camera.height)
        self.T_BC = home_camera_pose()
        self.R = self.T_BC[:3, :3]
        self.o = self.T_BC[:3, 3]

    def to_cam(self, p) -> np.ndarray:
        return (np.asarray(p, float) - self.o) @ self.R

    def project(self, p) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (k×2) and camera-frame z (k) of the points ``p`` (k×3 or 3)."""
        pc = np.atleast_2d(self.to_cam(p))
        z = pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = np.stack([self.K[0, 0] * pc[:, 0] / z + self.K[0, 2], self.K[1, 1] * pc[:, 1] / z + self.K[1, 2]], 1)
        return uv, z

    def disc(self, centre, radius) -> tuple[np.ndarray, float, float]:
        """Projected centre (px), approximate apparent radius (px) and centre depth of a sphere."""
        uv, z = self.project(centre)
        dist = float(np.linalg.norm(np.asarray(centre, float) - self.o))
        ang = math.asin(min(0.999, radius / dist))
        return uv[0], float(self.K[0, 0] * math.tan(ang) * dist / max(z[0], 1e-6)), float(z[0])


# ---------------------------------------------------------------------------------------------------
# The generator
# ---------------------------------------------------------------------------------------------------

# Region of fruit centres (m): radial distance from the base axis, height, lateral.
_RHO = (0.54, 0.80)
_Z = (0.30, 0.72)
_Y_MAX = 0.33
_GAP_FRUIT = 0.004        # min gap between two fruit surfaces
_GAP_STATIC = 0.006       # min gap between a fruit and any branch / the trunk
_GAP_LEAF = 0.006         # min gap between a leaf blade and a fruit
_LEAF_AREAL_DENSITY = 1.2  # kg/m² of blade (a stiff plastic leaf); sets the mass in the world
_LEAF_DAMPING_RATIO = 0.5


def _leaf_damping(size: Vec3, stiffness: float) -> float:
    """Hinge damping for a damping ratio of 0.5 with the blade's inertia about its base."""
    length, width, _ = size
    mass = _LEAF_AREAL_DENSITY * math.pi / 4 * length * width
    inertia = mass * (length * length / 4 + length * length / 16)  # centre at L/2, + ellipse spread
    return float(2 * _LEAF_DAMPING_RATIO * math.sqrt(stiffness * inertia))


def leaf_mass(size: Vec3) -> float:
    """The blade's mass (kg) from its size, as the world builds it."""
    return float(_LEAF_AREAL_DENSITY * math.pi / 4 * size[0] * size[1])


def _corridor_blocked(centre, branch: BranchSpec) -> bool:
    """Whether a branch crosses the space the gripper, wrist and camera sweep on a horizontal radial
    approach to the fruit at ``centre`` (from 0.15 m out to 1 cm past the centre)."""
    c = np.asarray(centre, float)
    u = -harvest_direction(c)[:2]
    rho_c = float(np.hypot(c[0], c[1]))
    p0, p1 = np.asarray(branch.p0, float), np.asarray(branch.p1, float)
    n = max(2, int(np.linalg.norm(p1 - p0) / 0.01) + 1)
    pts = p0 + np.linspace(0, 1, n)[:, None] * (p1 - p0)
    along = pts[:, :2] @ u
    lateral = np.abs(pts[:, 0] * u[1] - pts[:, 1] * u[0])
    dz = pts[:, 2] - c[2]
    br = branch.radius
    hit = (along > 0.15) & (along < rho_c + 0.01) & (lateral < 0.065 + br) & (dz > -0.085 - br) & (dz < 0.045 + br)
    return bool(np.any(hit))


def _segment_hits_sphere(a, b, centre, radius) -> bool:
    return point_segment_distance(centre, a, b) < radius


class _Generator:
    def __init__(self, seed: int, n_fruits: int, leaf_density: float, cluster: float, pull_force: float, camera,
                 front_leaves: int | None = None):
        if front_leaves is not None and front_leaves not in (0, 1, 2, 3, 4):
            raise ValueError(f"front_leaves must be 0, 1, 2, 3 or 4 (got {front_leaves})")
        self.front_leaves = front_leaves
        if n_fruits < 1:
            raise ValueError(f"n_fruits must be ≥ 1 (got {n_fruits})")
        if not 0.0 <= leaf_density <= 1.0:
            raise ValueError(f"leaf_density must lie in [0, 1] (got {leaf_density})")
        if not 0.0 <= cluster <= 1.0:
            raise ValueError(f"cluster must lie in [0, 1] (got {cluster})")
        self.rng = np.random.default_rng(seed)
        self.seed, self.n_fruits, self.density, self.cluster = seed, n_fruits, leaf_density, cluster
        self.pull_force = pull_force
        self.geometry = arm_geometry()
        self.view = _View(camera)
        rng = self.rng
        xt, yt = 1.0 + rng.uniform(-0.02, 0.02), rng.uniform(-0.04, 0.04)
        self.trunk = BranchSpec((xt, yt, 0.0), (xt, yt, 0.95), 0.035)
        self.fruits: list[dict] = []    # centre, radius, anchor, group
        self.branches: list[BranchSpec] = []
        self.groups: list[dict] = []    # branch index, last anchor axis point, members

    # -- fruit checks ----------------------------------------------------------------------------
    def _fruit_ok(self, c, r, anchor, new_branch: BranchSpec | None, group: int | None) -> bool:
        rho = math.hypot(c[0], c[1])
        if not (_RHO[0] <= rho <= _RHO[1] and _Z[0] <= c[2] <= _Z[1] and abs(c[1]) <= _Y_MAX):
            return False
        for f in self.fruits:
            if np.linalg.norm(c - f["centre"]) < r + f["radius"] + _GAP_FRUIT:
                return False
        branches = self.branches + ([new_branch] if new_branch is not None else [])
        for b in branches + [self.trunk]:
            gap = _GAP_STATIC if b is not self.trunk else 0.02
            if point_segment_distance(c, b.p0, b.p1) < r + b.radius + gap:
                return False
            if _corridor_blocked(c, b):
                return False
        if new_branch is not None:  # the new branch must stay clear of the fruits already placed
            for f in self.fruits:
                if point_segment_distance(f["centre"], new_branch.p0, new_branch.p1) < f["radius"] + new_branch.radius + _GAP_STATIC:
                    return False
                if _corridor_blocked(f["centre"], new_branch):
                    return False
        if not reachable(c, r, anchor, self.geometry):
            return False
        # Whole disc inside the home image, comfortably in front of the camera.
        uv, rad_px, z = self.view.disc(c, r)
        m = rad_px + 8
        if z < 0.3 or not (m <= uv[0] <= self.view.width - m and m <= uv[1] <= self.view.height - m):
            return False
        # The harvest point is not hidden from the home camera by a branch or the trunk (leaves, which
        # can be pushed aside, may hide it; so may a fruit of the same cluster).
        hp = harvest_point(c, r, anchor)
        for b in branches + [self.trunk]:
            if segment_segment_distance(self.view.o, hp, b.p0, b.p1) < b.radius + 0.002:
                return False
        for f in self.fruits:
            if group is not None and f["group"] == group:
                continue
            if _segment_hits_sphere(self.view.o, hp, f["centre"], f["radius"]):
                return False
            # …and this fruit does not hide the harvest point of one placed before (other groups).
            hp_f = harvest_point(f["centre"], f["radius"], f["anchor"])
            if _segment_hits_sphere(self.view.o, hp_f, c, r):
                return False
        return True

    def _new_group(self) -> bool:
        rng = self.rng
        for _ in range(400):
            rho = rng.uniform(*_RHO)
            az = rng.uniform(-0.45, 0.45)
            c = np.array([rho * math.cos(az), rho * math.sin(az), rng.uniform(*_Z)])
            r = rng.uniform(0.035, 0.040)
            stem = rng.uniform(0.015, 0.035)
            br = rng.uniform(0.008, 0.012)
            anchor = c + np.array([0.0, 0.0, r + stem])
            axis_pt = anchor + np.array([0.0, 0.0, br])
            tip = axis_pt + 0.02 * harvest_direction(c)  # 2 cm towards the robot
            tp = np.array(self.trunk.p0)
            zt = float(np.clip(axis_pt[2] + rng.uniform(-0.10, 0.08), 0.30, 0.90))
            branch = BranchSpec(_vec([tp[0], tp[1], zt]), _vec(tip), br)
            gid = len(self.groups)
            if self._fruit_ok(c, r, anchor, branch, gid):
                self.branches.append(branch)
                self.groups.append({"branch": len(self.branches) - 1, "last_axis": axis_pt, "members": 1})
                self.fruits.append({"centre": c, "radius": r, "anchor": anchor, "group": gid})
                return True
        return False

    def _join_group(self, gid: int) -> bool:
        rng = self.rng
        g = self.groups[gid]
        b = self.branches[g["branch"]]
        towards_trunk = _unit(np.asarray(b.p0) - g["last_axis"])
        for _ in range(100):
            step = rng.uniform(0.04, 0.09)
            axis_pt = g["last_axis"] + step * towards_trunk
            if np.linalg.norm(axis_pt - np.asarray(b.p0)) < 0.12:
                continue
            r = rng.uniform(0.035, 0.040)
            stem = rng.uniform(0.008, 0.06)
            anchor = axis_pt - np.array([0.0, 0.0, b.radius])
            c = anchor - np.array([0.0, 0.0, r + stem])
            # A fruit of the same cluster may touch-close its neighbours but not intersect them.
            if self._fruit_ok(c, r, anchor, None, gid):
                g["last_axis"] = axis_pt
                g["members"] += 1
                self.fruits.append({"centre": c, "radius": r, "anchor": anchor, "group": gid})
                return True
        return False

    # -- leaves -------------------------------------------------------------------------------------
    def _leaf_ok(self, leaf: LeafSpec) -> bool:
        pts = leaf.sample_points()
        if np.any(pts[:, 0] < 0.40) or np.any(pts[:, 2] < 0.05):
            return False
        half_t = 0.5 * leaf.size[2]
        for f in self.fruits:
            if np.min(np.linalg.norm(pts - f["centre"], axis=1)) < f["radius"] + half_t + _GAP_LEAF:
                return False
        return True

    def _leaf_from_blade(self, centre, d, v, size, stiffness) -> LeafSpec:
        """A leaf whose blade (at rest) is centred at ``centre`` with length along ``d`` and normal ``v``."""
        d = _unit(d - (d @ v) * v)
        if d[2] > 0:  # hinge at the upper end, blade hanging from it
            d = -d
        a = _unit(np.cross(v, d))
        hinge = np.asarray(centre) - 0.5 * size[0] * d
        d0 = _reference_direction(a)
        rest = _signed_angle(d0, d, a)
        return LeafSpec(_vec(hinge), _vec(a), float(rest), size, float(stiffness), _leaf_damping(size, stiffness))

    def _random_leaf_size(self):
        rng = self.rng
        return (float(rng.uniform(0.075, 0.11)), float(rng.uniform(0.032, 0.048)), 0.004)

    def _front_leaves(self, f: dict, level: int) -> list[LeafSpec]:
        """``level`` leaves in front of fruit ``f`` (from the home camera), each covering a side of its
        outline: level 1 ≈ φ 0.25–0.5, level 2 ≈ 0.5–0.75, level 3 ≈ 0.75–1, level 4 the same through
        a smaller window."""
        rng = self.rng
        view = self.view
        c, r = f["centre"], f["radius"]
        dist = float(np.linalg.norm(c - view.o))
        v = _unit(c - view.o)
        e2 = _unit(np.array([0.0, 0.0, 1.0]) - v[2] * v)
        e1 = np.cross(e2, v)
        out: list[LeafSpec] = []
        psi0 = rng.uniform(0, 2 * math.pi)
        for k in range(level):
            for _ in range(30):
                gap = rng.uniform(0.012, 0.03)
                dp = dist - r - gap
                radius_p = dp * math.tan(math.asin(r / dist))
                psi = psi0 + k * 2 * math.pi / level + rng.uniform(-0.3, 0.3)
                w = math.cos(psi) * e1 + math.sin(psi) * e2
                size = self._random_leaf_size()
                inner = radius_p * (rng.uniform(0.45, 0.75) if level == 1 else rng.uniform(0.35, 0.6))
                centre = view.o + v * dp + w * (inner + 0.5 * size[1])
                d = _rotate(np.cross(v, w), v, rng.uniform(-0.25, 0.25))
                leaf = self._leaf_from_blade(centre, d, v, size, rng.uniform(0.02, 0.04))
                if self._leaf_ok(leaf):
                    out.append(leaf)
                    break
        return out

    def _decorative_leaf(self) -> LeafSpec | None:
        rng = self.rng
        view = self.view
        discs = [(*view.disc(f["centre"], f["radius"]), f) for f in self.fruits]
        for _ in range(60):
            b = self.branches[rng.integers(len(self.branches))] if self.branches and rng.random() < 0.85 else self.trunk
            t = rng.uniform(0.15, 1.0) if b is not self.trunk else rng.uniform(0.4, 1.0)
            p = np.asarray(b.p0) + t * (np.asarray(b.p1) - np.asarray(b.p0))
            d = _unit(rng.normal(size=3) + np.array([0.0, 0.0, -0.6]))
            a = _unit(np.cross(d, rng.normal(size=3)))
            size = self._random_leaf_size()
            stiffness = rng.uniform(0.02, 0.04)
            d0 = _reference_direction(a)
            d = _unit(d - (d @ a) * a)
            leaf = LeafSpec(_vec(p + b.radius * d), _vec(a), float(_signed_angle(d0, d, a)), size,
                            float(stiffness), _leaf_damping(size, stiffness))
            if not self._leaf_ok(leaf):
                continue
            uv, z = view.project(leaf.sample_points())
            covers = False
            for (fuv, frad, fz, _f) in discs:
                near = np.linalg.norm(uv - fuv, axis=1) < frad + 6
                if np.any(near & (z < fz + 0.02)):
                    covers = True
                    break
            if not covers:
                return leaf
        return None

    # -- all of it ---------------------------------------------------------------------------------
    def run(self, name: str) -> Layout:
        rng = self.rng
        while len(self.fruits) < self.n_fruits:
            joinable = [i for i, g in enumerate(self.groups) if g["members"] < 3]
            ok = False
            if joinable and rng.random() < self.cluster:
                ok = self._join_group(joinable[-1] if rng.random() < 0.7 else int(rng.choice(joinable)))
            if not ok:
                ok = self._new_group()
            if not ok:
                raise ValueError(f"seed {self.seed}: could not place {self.n_fruits} fruits "
                                 f"(placed {len(self.fruits)}); ask for fewer")
        leaves: list[LeafSpec] = []
        p = self.density
        if self.front_leaves is None:
            levels = rng.binomial(3, p, size=len(self.fruits))
        else:
            levels = np.full(len(self.fruits), self.front_leaves)
        for f, level in zip(self.fruits, levels):
            if level > 0:
                leaves.extend(self._front_leaves(f, int(level)))
        n_deco = int(round(2 + 10 * p)) + len(self.branches)
        for _ in range(n_deco):
            leaf = self._decorative_leaf()
            if leaf is not None:
                leaves.append(leaf)
        fruits = tuple(FruitSpec(i, _vec(f["centre"]), float(f["radius"]), _vec(f["anchor"]), float(self.pull_force))
                       for i, f in enumerate(self.fruits))
        return Layout(name=name, seed=int(self.seed), fruits=fruits, leaves=tuple(leaves),
                      branches=tuple(self.branches), trunk=self.trunk)


def generate_layout(seed: int, n_fruits: int = 6, leaf_density: float = 0.35, *, cluster: float = 0.0,
                    pull_force: float = 5.0, name: str | None = None, camera=None,
                    front_leaves: int | None = None) -> Layout:
    """A seeded random layout: same arguments → identical layout.

    - ``n_fruits`` oranges (r 35–40 mm), each reachable with a horizontal radial approach, its whole
      disc inside the home camera's image, its harvest point not hidden from the home camera by a
      branch, the trunk or a fruit of another cluster; fruits never intersect each other, a branch or
      the trunk, and no branch crosses the approach corridor in front of a fruit.
    - ``leaf_density`` ∈ [0, 1]: each fruit gets Binomial(3, leaf_density) *front* leaves between it
      and the home camera, each covering one side of its outline (0 leaves: φ ≈ 0; 1: φ ≈ 0.25–0.5;
      2: ≈ 0.5–0.75; 3: ≈ 0.75–1, a window between leaves), plus round(2 + 10·leaf_density) + one per
      branch decorative leaves on the branches that cover no fruit in the home view.
    - ``front_leaves`` ∈ {0, …, 4}: every fruit gets exactly that many front leaves instead of the
      binomial draw (4: a small window between them), as in the occlusion experiment's layouts
      (:data:`OCCLUSION_LAYOUTS`); ``leaf_density`` then only sets the number of decorative leaves.
    - ``cluster`` ∈ [0, 1]: probability that the next fruit hangs from the same branch as the previous
      one, just behind it (up to 3 per branch): occlusion by a neighbouring fruit.
    - ``pull_force``: the magnet's hold (N), the same for every fruit as in the paper.
    - ``camera``: intrinsics (a :class:`~harvest_bt.drivers.sim.render.CameraConfig`) of the home view.

    Raises ValueError when the fruits do not fit (too many for the reachable region).
    """
    return _Generator(int(seed), int(n_fruits), float(leaf_density), float(cluster), float(pull_force),
                      camera, front_leaves).run(name or f"seed-{int(seed)}")


#: The arguments a generated layout takes besides its seed (``layout_params`` of the sim profile) and
#: their types.
GENERATOR_PARAMS: dict[str, type] = {"n_fruits": int, "leaf_density": float, "cluster": float,
                                     "pull_force": float, "front_leaves": int}

#: The canopies demonstrations are collected on (:func:`mixed_canopy_params`): the range the four
#: evaluation layouts span — 5 to 7 fruits, sparse (leaf density 0.1) to dense (0.85) foliage, a
#: quarter of the canopies clustered (fruit behind fruit, like ``clustered``'s 0.8).
MIXED_CANOPY = {"n_fruits": (5, 7), "leaf_density": (0.05, 0.9), "clustered_share": 0.25, "cluster": (0.5, 0.9)}


def mixed_canopy_params(seed: int) -> dict[str, Any]:
    """Generator arguments for one demonstration canopy, drawn from :data:`MIXED_CANOPY` by ``seed``
    (same seed → same arguments). Without them every generated layout has :func:`generate_layout`'s
    defaults (6 fruits, leaf density 0.35, no clusters), so a policy never sees dense or clustered
    foliage before it is evaluated on it."""
    rng = np.random.default_rng([int(seed), 0xCA40])
    low, high = MIXED_CANOPY["n_fruits"]
    clustered = bool(rng.random() < MIXED_CANOPY["clustered_share"])
    return {"n_fruits": int(rng.integers(low, high + 1)),
            "leaf_density": round(float(rng.uniform(*MIXED_CANOPY["leaf_density"])), 3),
            "cluster": round(float(rng.uniform(*MIXED_CANOPY["cluster"])), 3) if clustered else 0.0}


# ---------------------------------------------------------------------------------------------------
# The paper's four layouts
# ---------------------------------------------------------------------------------------------------


#: The generator arguments of the four named layouts (the paper's 4 evaluation layouts).
PRESET_PARAMS: dict[str, dict[str, Any]] = {
    "sparse": {"seed": 11, "n_fruits": 5, "leaf_density": 0.1},
    "moderate": {"seed": 23, "n_fruits": 6, "leaf_density": 0.4},
    "dense": {"seed": 37, "n_fruits": 7, "leaf_density": 0.85},
    "clustered": {"seed": 41, "n_fruits": 7, "leaf_density": 0.25, "cluster": 0.8},
    # the occlusion experiment (Table II by level): every fruit behind exactly k front leaves
    "occlusion-0": {"seed": 53, "n_fruits": 6, "leaf_density": 0.0, "front_leaves": 0},
    "occlusion-1": {"seed": 59, "n_fruits": 6, "leaf_density": 1 / 3, "front_leaves": 1},
    "occlusion-2": {"seed": 61, "n_fruits": 6, "leaf_density": 2 / 3, "front_leaves": 2},
    "occlusion-3": {"seed": 67, "n_fruits": 6, "leaf_density": 1.0, "front_leaves": 4},
}


def _preset_layout(name: str) -> Layout:
    return generate_layout(name=name, **PRESET_PARAMS[name])


def sparse() -> Layout:
    """``sparse``: 5 oranges hanging free on separate branches, few leaves (seed 11, leaf_density 0.1).

    The easy end of Table II: from the home view four fruits have φ = 0 and one a leaf over its edge
    (φ ≈ 0.4); every harvest point is visible.
    """
    return _preset_layout("sparse")


def moderate() -> Layout:
    """``moderate``: 6 oranges on separate branches, one or two leaves in front of most of them
    (seed 23, leaf_density 0.4): φ from the home view ≈ 0.23, 0.26, 0.30, 0.56, 0.68, 0.90 — every
    occlusion level once or twice; every harvest point visible.
    """
    return _preset_layout("moderate")


def dense() -> Layout:
    """``dense``: 7 oranges deep in the foliage (seed 37, leaf_density 0.85): two or three leaves in
    front of most fruits, φ ≈ 0.64 for one and 0.8–1.0 for the others, some seen only through a
    window between leaves (visible fraction down to a few %, harvest point hidden for two).
    """
    return _preset_layout("dense")


def clustered() -> Layout:
    """``clustered``: 7 oranges in clusters of two or three along shared branches (seed 41, cluster
    0.8, leaf_density 0.25): the rear fruit of a cluster is partly hidden by the one in front, whose
    outline in turn borders its neighbours; φ ≈ 0.24–0.68 with one rear fruit at φ ≈ 1 (9 % visible).
    Least-occluded-first matters: reaching a rear fruit first plows through the front ones.
    """
    return _preset_layout("clustered")


#: The four named layouts (the paper's 4 evaluation layouts): name → a function building it.
PRESETS: dict[str, Callable[[], Layout]] = {"sparse": sparse, "moderate": moderate, "dense": dense,
                                             "clustered": clustered}


#: What k front leaves per fruit give (ground-truth φ of the whole outline from the home view; the
#: pipeline's φ of eq. 7, on the detector's mask and the depth image, reads lower).
FRONT_LEAVES_GIVE = ("φ ≈ 0", "φ ≈ 0.25–0.5", "φ ≈ 0.5–0.75", "φ ≈ 0.75–1, the fruit seen through a window",
                     "φ ≈ 0.75–1 with a third or less of the fruit visible through a small window")


def _occlusion_layout(level: int) -> Callable[[], Layout]:
    name = f"occlusion-{level}"
    params = PRESET_PARAMS[name]
    leaves = params["front_leaves"]

    def build() -> Layout:
        return _preset_layout(name)

    build.__name__ = name.replace("-", "_")
    build.__doc__ = (f"``{name}``: 6 oranges on separate branches, every one behind exactly {leaves} front "
                     f"{'leaf' if leaves == 1 else 'leaves'} (seed {params['seed']}): "
                     f"{FRONT_LEAVES_GIVE[leaves]} from the home view. Level {level} of the occlusion "
                     "experiment (Table II with every level populated: ``harvest-bt eval --layouts "
                     "occlusion``), not one of the paper's protocol layouts.")
    return build


#: The occlusion experiment's layouts, light to heavy: name → a function building it (0, 1, 2 and 4
#: front leaves per fruit: with 3, the pipeline's φ at selection stays below 0.75 for most fruits).
OCCLUSION_LAYOUTS: dict[str, Callable[[], Layout]] = {f"occlusion-{k}": _occlusion_layout(k) for k in range(4)}

#: Every named layout: the protocol's presets, then the occlusion experiment's.
NAMED_LAYOUTS: dict[str, Callable[[], Layout]] = {**PRESETS, **OCCLUSION_LAYOUTS}

#: salt of the variant seeds (:func:`variant_seed`), so they are not the demonstrations' seeds
_VARIANT_SALT = 0x5EED_7A21


def variant_seed(name: str, variant: int, retry: int = 0) -> int:
    """The generator seed of variant ``variant`` ≥ 1 of preset ``name`` (``retry``: the next one when a
    seed's fruits do not fit). Derived from the preset's seed through a salted ``SeedSequence``, never
    one of the four presets' seeds."""
    base = PRESET_PARAMS[name]["seed"]
    preset_seeds = {p["seed"] for p in PRESET_PARAMS.values()}
    k = 0
    while True:
        words = [int(base), int(variant), int(retry), _VARIANT_SALT] + ([k] if k else [])
        seed = int(np.random.SeedSequence(words).generate_state(1, dtype=np.uint32)[0] % (2**31 - 16))
        if seed not in preset_seeds:
            return seed
        k += 1


def preset_variant(name: str, variant: int = 0) -> Layout:
    """Preset ``name`` (``variant`` 0) or another layout of the same kind: the preset's generator
    arguments (fruit count, leaf density, clustering) with :func:`variant_seed` — same arguments, same
    layout. Named ``"<name>~<variant>"``. ValueError for an unknown name or a negative variant."""
    if name not in NAMED_LAYOUTS:
        raise ValueError(f"unknown layout preset {name!r}; presets: {', '.join(NAMED_LAYOUTS)}")
    variant = int(variant)
    if variant < 0:
        raise ValueError(f"layout variant must be ≥ 0, got {variant}")
    if variant == 0:
        return preset(name)
    params = {k: v for k, v in PRESET_PARAMS[name].items() if k != "seed"}
    for retry in range(100):
        try:
            return generate_layout(variant_seed(name, variant, retry), name=f"{name}~{variant}", **params)
        except ValueError:  # the fruits did not fit with this seed: the next derived one
            continue
    raise ValueError(f"no {name} layout variant {variant} fits after 100 seeds")  # pragma: no cover


def list_layouts() -> list[str]:
    """The named layouts: the protocol's presets (:data:`PRESETS`), then the occlusion experiment's."""
    return list(NAMED_LAYOUTS)


@lru_cache(maxsize=None)
def _preset_cached(name: str) -> Layout:
    layout = NAMED_LAYOUTS[name]()
    return Layout(layout.name, layout.seed, layout.fruits, layout.leaves, layout.branches, layout.trunk,
                  description=(NAMED_LAYOUTS[name].__doc__ or "").strip())


def preset(name: str) -> Layout:
    """The named layout; ValueError naming them all for an unknown name."""
    if name not in NAMED_LAYOUTS:
        raise ValueError(f"unknown layout preset {name!r}; presets: {', '.join(NAMED_LAYOUTS)}")
    return _preset_cached(name)
