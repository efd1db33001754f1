"""The candidate set C_t of paper §III-B/C: eq. (4)–(7) composed into one pass over a frame.

Each detection is worked on in a crop of the frame that holds everything its result depends on: the
mask's bounding box grown by r+1 px (eq. 7's dilated boundary, eq. 5's EDT) and eq. (5)'s search
window around u_i. The functions of :mod:`perception` and :mod:`occlusion` give the same answer on such
a crop as on the full frame, at a fraction of the cost.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from harvest_bt.method.occlusion import occlusion_index
from harvest_bt.method.params import PERCEPTION
from harvest_bt.method.perception import (
    backproject,
    filter_by_confidence,
    mask_bbox,
    mask_median_depth,
    round_pixel,
    select_harvest_pixel,
    transform_point,
)
from harvest_bt.types import Candidate, Detection, RGBDFrame


def _work_box(mask: np.ndarray, u: np.ndarray, window: int, pad: int) -> tuple[slice, slice] | None:
    """Union of the mask's bounding box grown by ``pad`` and the eq. (5) window at u, clipped to the
    frame; None for an empty mask."""
    box = mask_bbox(mask, pad=pad)
    if box is None:
        return None
    rows, cols = box
    h, w = mask.shape
    col, row = round_pixel(u)
    half = window // 2
    wr0, wr1 = max(row - half, 0), min(row + half + 1, h)
    wc0, wc1 = max(col - half, 0), min(col + half + 1, w)
    if wr0 < wr1 and wc0 < wc1:
        rows = slice(min(rows.start, wr0), max(rows.stop, wr1))
        cols = slice(min(cols.start, wc0), max(cols.stop, wc1))
    return rows, cols


def build_candidates(
    frame: RGBDFrame,
    detections: Sequence[Detection],
    T_BC: np.ndarray,
    c_min: float = PERCEPTION.c_min,
    tau_z: float = PERCEPTION.tau_z,
    window: int = PERCEPTION.window,
    lambda_d: float = PERCEPTION.lambda_d,
    lambda_z: float = PERCEPTION.lambda_z,
    delta: float = PERCEPTION.delta,
    r: int = PERCEPTION.r,
    compute_occlusion: bool = True,
) -> list[Candidate]:
    """Eq. (4)–(7): confidence floor, median mask depth, harvest pixel u*, back-projection into the base
    frame with ``frame.K``, ``frame.distortion`` and ``T_BC``, occlusion index. Candidates come back in
    detection order with ``priority`` unset (the scheduler fills it).

    A detection is dropped when its mask has no valid depth or eq. (5) finds no depth-consistent pixel.
    The occluders of eq. (7) are the masks of every *other* detection that passed the confidence floor,
    including detections later dropped for depth: they are still fruits in front of or beside this one.
    """
    kept = filter_by_confidence(detections, c_min)
    masks = [np.asarray(d.mask, dtype=bool) for d in kept]
    depth = frame.depth
    candidates: list[Candidate] = []
    for i, det in enumerate(kept):
        box = _work_box(masks[i], det.u, window, pad=max(r, 0) + 1)
        if box is None:
            continue
        rows, cols = box
        offset = np.array([cols.start, rows.start], dtype=np.int64)
        mask_c, depth_c = masks[i][box], depth[box]
        z_med = mask_median_depth(depth_c, mask_c)
        if z_med is None:
            continue
        u_crop = np.asarray(det.u, dtype=float) - offset
        pixel = select_harvest_pixel(depth_c, mask_c, u_crop, z_med, tau_z, window, lambda_d, lambda_z)
        if pixel is None:
            continue
        u_star = pixel + offset
        P_C = backproject(u_star, float(depth[u_star[1], u_star[0]]), frame.K, frame.distortion)
        phi = 0.0
        if compute_occlusion:
            others = [m[box] for j, m in enumerate(masks) if j != i]
            phi = occlusion_index(mask_c, others, depth_c, z_med, delta, r)
        P_B = transform_point(T_BC, P_C)
        candidates.append(Candidate(detection=det, u_star=u_star, z_med=z_med, P_C=P_C, P_B=P_B, phi=phi,
                                    T_BC=T_BC))
    return candidates
