"""Carrying the target mask M̂ into the current view of the moving eye-in-hand camera.

Eq. (10) compares a detection's mask with M̂, the target's mask of the last match. On an
eye-in-hand camera that approaches the fruit between cycles (k = 50 actions, several centimetres)
the fruit grows and shifts in the image, so the raw M̂ soon stops overlapping the fruit it came
from, most of all after a hold of several cycles. With the camera poses of both frames known
(eq. 6), M̂ is moved as the fruit's image moves: a similarity warp about the projection of P̂,
scaled by the depth ratio (the fruit treated as fronto-parallel at P̂'s depth). This is our
addition to the paper's step 1, on by default and switchable per tree (``compensate_motion``).
"""

from __future__ import annotations

import cv2
import numpy as np


def transfer_mask(mask: np.ndarray, P_B: np.ndarray, T_BC_from: np.ndarray, T_BC_to: np.ndarray,
                  K: np.ndarray) -> np.ndarray:
    """M̂ observed from camera pose ``T_BC_from``, predicted in the view from ``T_BC_to``.

    Returns an all-false mask when P̂ is behind either camera.
    """
    P = np.append(np.asarray(P_B, float), 1.0)
    P_a = (np.linalg.inv(T_BC_from) @ P)[:3]
    P_b = (np.linalg.inv(T_BC_to) @ P)[:3]
    if P_a[2] <= 0 or P_b[2] <= 0:
        return np.zeros_like(mask, dtype=bool)
    u_a = (K @ (P_a / P_a[2]))[:2]
    u_b = (K @ (P_b / P_b[2]))[:2]
    s = P_a[2] / P_b[2]
    A = np.array([[s, 0.0, u_b[0] - s * u_a[0]], [0.0, s, u_b[1] - s * u_a[1]]])
    h, w = mask.shape
    warped = cv2.warpAffine(mask.astype(np.uint8), A, (w, h), flags=cv2.INTER_NEAREST, borderValue=0)
    return warped.astype(bool)
