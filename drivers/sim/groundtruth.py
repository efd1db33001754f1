"""Per-frame ground truth of the simulated canopy: what an annotator would mark on a rendered frame.

For every fruit still on the tree and visible in a :class:`~.render.RenderOutput`:
the visible instance mask (from the segmentation render), the visible fraction of its disc, the
annotated harvest point in B and in pixels, whether that pixel shows the fruit, and the occlusion
index φ of eq. (7) computed exactly as the method does (:func:`harvest_bt.method.occlusion.occlusion_index`,
with the other fruits' masks and the rendered depth).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike

from harvest_bt.method.approach import approach_axis
from harvest_bt.method.occlusion import occlusion_index
from harvest_bt.method.params import PERCEPTION
from harvest_bt.method.perception import mask_median_depth

from .layout import unit

#: Elevation of the annotated harvest point below the fruit's equator, away from the stem (rad).
HARVEST_POINT_ELEVATION = math.radians(15.0)


def annotated_harvest_point(centre: ArrayLike, radius: float, stem_anchor: ArrayLike,
                            elevation: float = HARVEST_POINT_ELEVATION,
                            body: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """The annotated harvest point (3-D, B): where a gripper approaching from the robot can close on
    the fruit body clear of the peduncle and the branch.

    Rule: take h, the horizontal unit vector from the fruit centre towards the robot's base axis
    (the approach axis reversed, :func:`~harvest_bt.method.approach.approach_axis`), and s, the unit
    vector from the centre to the stem anchor (up, for a hanging fruit). The point is on the sphere
    in the direction cos(β)·h − sin(β)·s (normalised), with β = ``elevation`` = 15°: the point of
    the body that faces the robot horizontally, moved a little below the equator, away from the
    stem. A gripper whose fingers close horizontally there grips the widest part of the body while
    the peduncle and the branch stay above its fingers. The layout generator places fruits by it
    too (reach and visibility of this point).

    ``body``: (semi-axes, R_B) of an ellipsoidal fruit (a randomised look,
    :meth:`~.world.SimWorld.fruit_body_axes`); the point is then where that direction leaves the
    ellipsoid. None or three equal semi-axes: the sphere of ``radius``.
    """
    c = np.asarray(centre, float)
    h = -approach_axis(c)
    s = np.asarray(stem_anchor, float) - c
    ns = np.linalg.norm(s)
    s = s / ns if ns > 1e-9 else np.array([0.0, 0.0, 1.0])
    u = unit(math.cos(elevation) * h - math.sin(elevation) * s)
    return c + _surface_distance(u, radius, body) * u


def _surface_distance(direction: np.ndarray, radius: float, body: tuple[np.ndarray, np.ndarray] | None) -> float:
    """Distance from the centre to the body's surface along the unit ``direction``."""
    if body is None or np.ptp(body[0]) == 0.0:
        return float(radius)
    axes, R = body
    return float(1.0 / np.linalg.norm((R.T @ direction) / axes))


def surface_normal(point: np.ndarray, centre: np.ndarray, body: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
    """Outward unit normal of the fruit's body at a surface ``point`` (sphere or ellipsoid)."""
    d = np.asarray(point, float) - np.asarray(centre, float)
    if body is None or np.ptp(body[0]) == 0.0:
        return unit(d)
    axes, R = body
    return unit(R @ ((R.T @ d) / axes ** 2))


@dataclass
class FruitTruth:
    """Ground truth of one fruit in one frame.

    ``visible_mask`` bool H×W (its segmentation pixels). ``visible_fraction``: visible pixels over the
    pixels of its unoccluded projected disc that lie in the image (a field-of-view cut is not
    occlusion). ``harvest_point_B`` (3), ``harvest_point_px`` (u, v) float, projected with K and T_BC.
    ``harvest_point_visible``: that pixel (rounded) is in the image, belongs to this fruit's visible
    mask, and the point faces the camera. ``phi``: occlusion index, eq. (7). ``z_med``: median mask
    depth used for φ. ``centre_B``, ``radius``: the fruit now. ``disc_pixels``/``visible_pixels``: the
    two counts of the fraction.
    """

    fruit_id: int
    visible_mask: np.ndarray
    visible_fraction: float
    harvest_point_B: np.ndarray
    harvest_point_px: np.ndarray
    harvest_point_visible: bool
    phi: float
    z_med: float | None
    centre_B: np.ndarray
    radius: float
    disc_pixels: int
    visible_pixels: int

    @property
    def mask(self) -> np.ndarray:
        return self.visible_mask


def project_points(points_B, K: np.ndarray, T_BC: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (k×2, (u, v)) and camera-frame depth z (k) of base-frame points (k×3)."""
    P = np.atleast_2d(np.asarray(points_B, float))
    R, t = T_BC[:3, :3], T_BC[:3, 3]
    pc = (P - t) @ R
    z = pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * pc[:, 0] / z + K[0, 2]
        v = K[1, 1] * pc[:, 1] / z + K[1, 2]
    return np.stack([u, v], axis=1), z


@lru_cache(maxsize=4)
def _unit_rays(shape: tuple[int, int], K_key: tuple[float, ...]) -> np.ndarray:
    fx, fy, cx, cy = K_key
    h, w = shape
    vs, us = np.mgrid[0:h, 0:w].astype(np.float32)
    rays = np.stack([(us - cx) / fx, (vs - cy) / fy, np.ones((h, w), np.float32)], axis=-1)
    rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
    rays.setflags(write=False)
    return rays


def projected_disc(centre_C, radius: float, K: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Bool H×W: the pixels whose ray meets the sphere (centre in the camera frame) — its exact
    unoccluded silhouette, clipped to the image."""
    c = np.asarray(centre_C, float)
    dist = float(np.linalg.norm(c))
    out = np.zeros(shape, dtype=bool)
    if dist <= radius or c[2] <= 0:
        return out if dist > radius else ~out
    cos_a = math.sqrt(1.0 - (radius / dist) ** 2)
    rays = _unit_rays(tuple(shape), (float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])))
    # Bounding box from the sphere's bounding cube (all in front of the camera: c_z > radius).
    h, w = shape
    if c[2] - radius > 1e-3:
        corners = c + radius * np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
        u = K[0, 0] * corners[:, 0] / corners[:, 2] + K[0, 2]
        v = K[1, 1] * corners[:, 1] / corners[:, 2] + K[1, 2]
        c0, c1 = max(int(math.floor(u.min())) - 1, 0), min(int(math.ceil(u.max())) + 2, w)
        r0, r1 = max(int(math.floor(v.min())) - 1, 0), min(int(math.ceil(v.max())) + 2, h)
        if c0 >= c1 or r0 >= r1:
            return out
    else:
        r0, r1, c0, c1 = 0, h, 0, w
    sub = rays[r0:r1, c0:c1] @ (c / dist).astype(np.float32)
    out[r0:r1, c0:c1] = sub >= cos_a
    return out


def ground_truth(world, render_output, min_pixels: int = 1, use_sensor_depth: bool = False,
                 delta: float = PERCEPTION.delta, r: int = PERCEPTION.r,
                 include_detached: bool = False) -> list[FruitTruth]:
    """Ground truth of the fruits still on the tree (magnet on) with at least ``min_pixels`` visible.

    φ uses the other fruits' visible masks (every other fruit in the frame, on the tree or not) and
    the noise-free rendered depth (``use_sensor_depth=True``: the noisy sensor depth, as the detector
    pipeline sees it), with the method's δ and r. ``include_detached`` also reports fruits off their
    magnet (e.g. in the gripper). Sorted by fruit id.
    """
    out = render_output
    seg = out.segmentation
    shape = seg.shape
    K, T_BC = np.asarray(out.K, float), np.asarray(out.T_BC, float)
    depth = out.depth if use_sensor_depth else out.depth_true
    ids_in_frame = [int(i) for i in np.unique(seg) if i >= 0]
    masks = {i: seg == i for i in ids_in_frame}
    R, t = T_BC[:3, :3], T_BC[:3, 3]
    cam_pos = t
    truths: list[FruitTruth] = []
    for fid in world.fruit_ids:
        state_attached = world.is_attached(fid)
        if not (state_attached or include_detached):
            continue
        mask = masks.get(fid)
        if mask is None:
            continue
        n_vis = int(np.count_nonzero(mask))
        if n_vis < min_pixels:
            continue
        centre = world.fruit_centre(fid)
        radius = world.fruit_radius(fid)
        anchor = world.fruit_stem_anchor(fid)
        disc = projected_disc((centre - t) @ R, radius, K, shape)
        n_disc = int(np.count_nonzero(disc))
        body = world.fruit_body_axes(fid)
        hp = annotated_harvest_point(centre, radius, anchor, body=body)
        uv, z = project_points(hp, K, T_BC)
        uv = uv[0]
        visible = False
        if z[0] > 0 and np.all(np.isfinite(uv)):
            ui, vi = int(math.floor(uv[0] + 0.5)), int(math.floor(uv[1] + 0.5))
            if 0 <= vi < shape[0] and 0 <= ui < shape[1] and mask[vi, ui]:
                normal = surface_normal(hp, centre, body)
                visible = bool(normal @ (cam_pos - hp) > 0)
        z_med = mask_median_depth(depth, mask)
        if z_med is None:
            phi = 0.0
        else:
            others = [masks[j] for j in ids_in_frame if j != fid]
            phi = float(occlusion_index(mask, others, depth, z_med, delta=delta, r=r))
        truths.append(FruitTruth(fruit_id=fid, visible_mask=mask, visible_fraction=min(1.0, n_vis / n_disc) if n_disc else 0.0,
                                 harvest_point_B=hp, harvest_point_px=uv, harvest_point_visible=visible, phi=phi,
                                 z_med=z_med, centre_B=centre, radius=radius, disc_pixels=n_disc, visible_pixels=n_vis))
    return truths
