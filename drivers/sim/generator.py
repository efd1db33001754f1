"""The layout generator: a seeded random canopy (demonstrations draw its arguments from :mod:`.canopies`).

:func:`generate_layout` hangs oranges (r = 35–40 mm) from branches growing from the trunk (x ≈ 1.0 m)
towards the robot: centres 0.54–0.80 m from the base axis, |y| ≤ 0.33 m, 0.30–0.72 m high, and only
where the arm reaches the fruit with the gripper approaching horizontally along the radial line from
the base (:func:`reachable`, with the closed-form IK of :mod:`harvest_bt.motion.closed_form`). Leaves
are flaps on spring hinges: *front* leaves are placed between a fruit and the home camera
(:class:`~.view.HomeView`) to occlude part of its outline (the generator's handle on the occlusion
index φ of eq. 7), *decorative* leaves hang off the branches without covering any fruit in the home
view. Same arguments, same layout.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from harvest_bt.method.approach import approach_axis, grasp_orientation
from harvest_bt.motion.closed_form import ArmGeometry, arm_geometry, arm_ik

from .groundtruth import annotated_harvest_point
from .layout import (
    BranchSpec,
    FruitSpec,
    Layout,
    LeafSpec,
    leaf_damping,
    point_segment_distance,
    reference_direction,
    rotate,
    segment_segment_distance,
    signed_angle,
    unit,
    vec3,
)
from .render import CameraConfig
from .view import HomeView


def reachable(centre: ArrayLike, radius: float, stem_anchor: ArrayLike, geometry: ArmGeometry | None = None,
              margin: float = 0.05, max_wrist_reach: float = 0.72, pregrasp: float = 0.12) -> bool:
    """Whether the arm reaches the fruit with a horizontal radial approach: the tcp at the pre-grasp
    point (``pregrasp`` m before the harvest point), at the harvest point and at the centre, each
    within the joint limits shrunk by ``margin`` and with the wrist centre at most
    ``max_wrist_reach`` from the shoulder (clear of the stretched-arm singularity)."""
    g = geometry or arm_geometry()
    c = np.asarray(centre, float)
    hp = annotated_harvest_point(c, radius, stem_anchor)
    u = approach_axis(c)  # the approach direction, from the base towards the fruit
    R = grasp_orientation(u)
    shoulder = np.array([0.0, 0.0, g.shoulder])
    for p in (hp - pregrasp * u, hp, c):
        wrist = p - g.wrist_to_tcp * u
        if np.linalg.norm(wrist - shoulder) > max_wrist_reach:
            return False
        if arm_ik(p, R, g, margin=margin) is None:
            return False
    return True


# Region of fruit centres (m): radial distance from the base axis, height, lateral.
_RHO = (0.54, 0.80)
_Z = (0.30, 0.72)
_Y_MAX = 0.33
_GAP_FRUIT = 0.004        # min gap between two fruit surfaces
_GAP_STATIC = 0.006       # min gap between a fruit and any branch / the trunk
_GAP_LEAF = 0.006         # min gap between a leaf blade and a fruit


def _corridor_blocked(centre, branch: BranchSpec) -> bool:
    """Whether a branch crosses the space the gripper, wrist and camera sweep on a horizontal radial
    approach to the fruit at ``centre`` (from 0.15 m out to 1 cm past the centre)."""
    c = np.asarray(centre, float)
    u = approach_axis(c)[:2]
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
    """One run of :func:`generate_layout`: fruits first (new branches or clusters), then the front
    and decorative leaves, each placement checked against everything placed before it."""

    def __init__(self, seed: int, n_fruits: int, leaf_density: float, cluster: float, pull_force: float,
                 camera: CameraConfig | None, front_leaves: int | None = None):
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
        self.view = HomeView(camera)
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
        hp = annotated_harvest_point(c, r, anchor)
        for b in branches + [self.trunk]:
            if segment_segment_distance(self.view.o, hp, b.p0, b.p1) < b.radius + 0.002:
                return False
        for f in self.fruits:
            if group is not None and f["group"] == group:
                continue
            if _segment_hits_sphere(self.view.o, hp, f["centre"], f["radius"]):
                return False
            # …and this fruit does not hide the harvest point of one placed before (other groups).
            hp_f = annotated_harvest_point(f["centre"], f["radius"], f["anchor"])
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
            tip = axis_pt - 0.02 * approach_axis(c)  # 2 cm towards the robot
            tp = np.array(self.trunk.p0)
            zt = float(np.clip(axis_pt[2] + rng.uniform(-0.10, 0.08), 0.30, 0.90))
            branch = BranchSpec(vec3([tp[0], tp[1], zt]), vec3(tip), br)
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
        towards_trunk = unit(np.asarray(b.p0) - g["last_axis"])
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
        d = unit(d - (d @ v) * v)
        if d[2] > 0:  # hinge at the upper end, blade hanging from it
            d = -d
        a = unit(np.cross(v, d))
        hinge = np.asarray(centre) - 0.5 * size[0] * d
        d0 = reference_direction(a)
        rest = signed_angle(d0, d, a)
        return LeafSpec(vec3(hinge), vec3(a), float(rest), size, float(stiffness), leaf_damping(size, stiffness))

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
        v = unit(c - view.o)
        e2 = unit(np.array([0.0, 0.0, 1.0]) - v[2] * v)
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
                d = rotate(np.cross(v, w), v, rng.uniform(-0.25, 0.25))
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
            d = unit(rng.normal(size=3) + np.array([0.0, 0.0, -0.6]))
            a = unit(np.cross(d, rng.normal(size=3)))
            size = self._random_leaf_size()
            stiffness = rng.uniform(0.02, 0.04)
            d0 = reference_direction(a)
            d = unit(d - (d @ a) * a)
            leaf = LeafSpec(vec3(p + b.radius * d), vec3(a), float(signed_angle(d0, d, a)), size,
                            float(stiffness), leaf_damping(size, stiffness))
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
        fruits = tuple(FruitSpec(i, vec3(f["centre"]), float(f["radius"]), vec3(f["anchor"]), float(self.pull_force))
                       for i, f in enumerate(self.fruits))
        return Layout(name=name, seed=int(self.seed), fruits=fruits, leaves=tuple(leaves),
                      branches=tuple(self.branches), trunk=self.trunk)


def generate_layout(seed: int, n_fruits: int = 6, leaf_density: float = 0.35, *, cluster: float = 0.0,
                    pull_force: float = 5.0, name: str | None = None, camera: CameraConfig | None = None,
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
      (:data:`~.presets.OCCLUSION_LAYOUTS`); ``leaf_density`` then only sets the number of decorative leaves.
    - ``cluster`` ∈ [0, 1]: probability that the next fruit hangs from the same branch as the previous
      one, just behind it (up to 3 per branch): occlusion by a neighbouring fruit.
    - ``pull_force``: the magnet's hold (N), the same for every fruit as in the paper.
    - ``camera``: intrinsics (a :class:`~.render.CameraConfig`) of the home view.

    Raises ValueError when the fruits do not fit (too many for the reachable region).
    """
    return _Generator(int(seed), int(n_fruits), float(leaf_density), float(cluster), float(pull_force),
                      camera, front_leaves).run(name or f"seed-{int(seed)}")


#: The arguments a generated layout takes besides its seed (``layout_params`` of the sim profile) and
#: their types.
GENERATOR_PARAMS: dict[str, type] = {"n_fruits": int, "leaf_density": float, "cluster": float,
                                     "pull_force": float, "front_leaves": int}
