"""Occlusion index φ_i of eq. (7) (eq:occlusion, paper §III-C): the fraction of a fruit's mask
boundary that lies within r px of an occluder (another fruit's mask, or nearer foliage).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

import cv2
import numpy as np

from harvest_bt.method.params import PERCEPTION
from harvest_bt.method.perception import mask_bbox, valid_depth


def inner_boundary(mask: np.ndarray) -> np.ndarray:
    """∂M of eq. (7): mask pixels with at least one 4-neighbour outside the mask.

    Pixels beyond the image edge are treated as inside the mask (neither non-mask nor occluder), so a
    mask pixel on the image border is boundary only if one of its in-image 4-neighbours is non-mask:
    the frame edge is a field-of-view cut, not an outline of the fruit.
    """
    mask = np.asarray(mask, dtype=bool)
    interior = mask.copy()
    interior[1:, :] &= mask[:-1, :]
    interior[:-1, :] &= mask[1:, :]
    interior[:, 1:] &= mask[:, :-1]
    interior[:, :-1] &= mask[:, 1:]
    return mask & ~interior


def occluder_set(
    mask_i: np.ndarray,
    other_masks: Sequence[np.ndarray],
    depth: np.ndarray,
    z_med: float,
    delta: float = PERCEPTION.delta,
) -> np.ndarray:
    """Ω_i of eq. (7): pixels of the other masks M_j plus pixels with valid depth D < z̃_i − δ, all
    outside M_i. Background farther than the fruit, and pixels without depth, are not occluders;
    other fruits count whatever their depth, as in the paper.
    """
    mask_i = np.asarray(mask_i, dtype=bool)
    with np.errstate(invalid="ignore"):
        omega = valid_depth(depth) & (depth < z_med - delta)
    for m in other_masks:
        omega |= np.asarray(m, dtype=bool)
    omega &= ~mask_i
    return omega


@lru_cache(maxsize=8)
def _disk(r: int) -> np.ndarray:
    """The structuring element of N_r: offsets with dx² + dy² ≤ r², built once per r.

    OpenCV's MORPH_ELLIPSE is not used: for r = 3 it also holds (±3, ±1), which lie √10 px away.
    """
    dy, dx = np.ogrid[-r : r + 1, -r : r + 1]
    return (dy**2 + dx**2 <= r**2).astype(np.uint8)


def occlusion_index(
    mask_i: np.ndarray,
    other_masks: Sequence[np.ndarray],
    depth: np.ndarray,
    z_med: float,
    delta: float = PERCEPTION.delta,
    r: int = PERCEPTION.r,
) -> float:
    """Eq. (7): φ_i = |∂M_i ∩ N_r(Ω_i)| / |∂M_i| ∈ [0, 1]; 0.0 for an empty boundary.

    N_r dilates by a Euclidean disk of radius r px, so it collects the boundary pixels within r px of
    an occluder, as the paper words it. r = 0 means no dilation; since Ω_i and ∂M_i are disjoint that
    gives φ = 0, so r ≥ 1 is needed for a meaningful index. The work is confined to the bounding box
    of M_i grown by r+1 px, which holds every pixel that can affect the result.
    """
    mask_i = np.asarray(mask_i, dtype=bool)
    box = mask_bbox(mask_i, pad=r + 1)
    if box is None:
        return 0.0
    m = mask_i[box]
    boundary = inner_boundary(m)
    n_boundary = np.count_nonzero(boundary)
    if n_boundary == 0:
        return 0.0
    omega = occluder_set(m, [o[box] for o in other_masks], depth[box], z_med, delta)
    if r > 0:
        omega = cv2.dilate(omega.view(np.uint8), _disk(r)).view(bool)
    return np.count_nonzero(boundary & omega) / n_boundary
