"""Harvest-point extraction, paper §III-B: confidence floor (eq. 4), depth-checked pixel (eq. 5),
back-projection into the base frame (eq. 6).

Equation numbers follow docs/design.md: eq. (4) = eq:detections, (5) = eq:pickpoint, (6) = eq:backproj.
All functions work on whatever same-shaped arrays they are given, so a caller may pass crops of the
frame (as :func:`harvest_bt.method.candidates.build_candidates` does) and get the same answer as on
the full frame, in crop coordinates.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.ndimage import distance_transform_edt

from harvest_bt.method.distortion import undistort_normalised
from harvest_bt.method.params import PERCEPTION
from harvest_bt.types import Detection, Distortion


def filter_by_confidence(detections: Sequence[Detection], c_min: float) -> list[Detection]:
    """Eq. (4)'s confidence floor: keep detections with c_i >= c_min, in input order."""
    return [d for d in detections if d.confidence >= c_min]


def valid_depth(depth: np.ndarray) -> np.ndarray:
    """Bool mask of pixels with usable depth: finite and > 0 (0/NaN = no depth, docs/design.md §3)."""
    with np.errstate(invalid="ignore"):
        return np.isfinite(depth) & (depth > 0)


def mask_bbox(mask: np.ndarray, pad: int = 0) -> tuple[slice, slice] | None:
    """Row and column slices of the mask's bounding box grown by ``pad`` px, clipped to the array.

    None for an empty mask. Used to confine per-fruit work to a small crop (eq. 5 and 7 speed).
    """
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask[rows[0] : rows[-1] + 1].any(axis=0))
    h, w = mask.shape
    return (
        slice(max(rows[0] - pad, 0), min(rows[-1] + pad + 1, h)),
        slice(max(cols[0] - pad, 0), min(cols[-1] + pad + 1, w)),
    )


def mask_median_depth(depth: np.ndarray, mask: np.ndarray) -> float | None:
    """The median mask depth z̃_i of eq. (5): median of the valid depth inside M_i, None if none."""
    mask = np.asarray(mask, dtype=bool)
    box = mask_bbox(mask)
    if box is None:
        return None
    d = depth[box][mask[box]]
    d = d[valid_depth(d)]
    if d.size == 0:
        return None
    return float(np.median(d))


def round_pixel(u: np.ndarray) -> np.ndarray:
    """Nearest integer pixel (col, row), halves rounded up (floor(u + 0.5)), independent of parity."""
    return np.floor(np.asarray(u, dtype=float) + 0.5).astype(np.int64)


def select_harvest_pixel(
    depth: np.ndarray,
    mask: np.ndarray,
    u: np.ndarray,
    z_med: float,
    tau_z: float = PERCEPTION.tau_z,
    window: int = PERCEPTION.window,
    lambda_d: float = PERCEPTION.lambda_d,
    lambda_z: float = PERCEPTION.lambda_z,
) -> np.ndarray | None:
    """The retained pixel u_i* of eq. (5), as an int array (col, row), or None if the fruit is dropped.

    ``u`` is rounded to the nearest pixel. If that pixel lies in the image, has valid depth and
    |D(u) − z̃| ≤ τ_z, it is kept as is (it need not lie inside the mask: the paper checks depth only).
    Otherwise the ``window``×``window`` square centred at u (clipped to the image) is searched over
    pixels inside M_i with valid depth, and u* = argmax λ_d·EDT(u; M_i) − λ_z·|D(u) − z̃|, where EDT
    is the Euclidean distance (px) to the nearest non-mask pixel (pixels beyond the image edge do not
    count as non-mask). Our reading of "if no pixel in the window satisfies the same threshold τ_z,
    the fruit is dropped": the argmax is restricted to pixels with |D − z̃| ≤ τ_z, and None is returned
    when there is none. Ties go to the first pixel in row-major order.
    """
    mask = np.asarray(mask, dtype=bool)
    h, w = depth.shape
    col, row = round_pixel(u)
    if 0 <= row < h and 0 <= col < w:
        d = depth[row, col]
        if np.isfinite(d) and d > 0 and abs(d - z_med) <= tau_z:
            return np.array([col, row], dtype=np.int64)

    half = window // 2
    r0, r1 = row - half, row + half + 1
    c0, c1 = col - half, col + half + 1
    box = mask_bbox(mask, pad=1)
    if box is None:
        return None
    # The window ∩ the mask's bounding box (grown by a one-pixel ring), in frame coordinates.
    br, bc = box
    wr0, wr1 = max(r0, br.start), min(r1, br.stop)
    wc0, wc1 = max(c0, bc.start), min(c1, bc.stop)
    if wr0 >= wr1 or wc0 >= wc1:
        return None
    win_d = depth[wr0:wr1, wc0:wc1]
    with np.errstate(invalid="ignore"):
        dz = np.abs(win_d - z_med)
        ok = mask[wr0:wr1, wc0:wc1] & valid_depth(win_d) & (dz <= tau_z)
    if not ok.any():
        return None
    # EDT over the bounding box and its ring: exact for every mask pixel, far cheaper than the frame.
    edt = distance_transform_edt(mask[box])
    win_edt = edt[wr0 - br.start : wr1 - br.start, wc0 - bc.start : wc1 - bc.start]
    score = np.where(ok, lambda_d * win_edt - lambda_z * dz, -np.inf)
    i, j = np.unravel_index(np.argmax(score), score.shape)
    return np.array([wc0 + j, wr0 + i], dtype=np.int64)


def backproject(u: np.ndarray, z: float, K: np.ndarray, distortion: Distortion | None = None) -> np.ndarray:
    """Eq. (6), first line: P_C = z · K⁻¹ [u; 1], the camera-frame point (OpenCV axes) of pixel u.

    With a lens ``distortion`` the pixel is undistorted first: P_C = z · [x; y; 1] with (x, y) its
    undistorted normalised coordinates (:func:`~.distortion.undistort_normalised`)."""
    if distortion is not None and not distortion.is_zero:
        x, y = undistort_normalised(np.asarray(u, dtype=float)[:2], K, distortion)
        return z * np.array([x, y, 1.0])
    uv1 = np.array([u[0], u[1], 1.0], dtype=float)
    return z * np.linalg.solve(np.asarray(K, dtype=float), uv1)


def transform_point(T: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Eq. (6), second line: [P'; 1] = T [P; 1] for a 4×4 homogeneous T."""
    T = np.asarray(T, dtype=float)
    return T[:3, :3] @ np.asarray(P, dtype=float) + T[:3, 3]


def camera_to_base(T_BE: np.ndarray, T_EC: np.ndarray) -> np.ndarray:
    """Eq. (6): T_BC = T_BE · T_EC, forward kinematics times the hand–eye calibration."""
    return np.asarray(T_BE, dtype=float) @ np.asarray(T_EC, dtype=float)
