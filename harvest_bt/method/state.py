"""Policy input vectors: the harvest-point state e_t of eq. (9) (eq:envstate) and the end-effector
state x_t (paper §III-A), laid out as in docs/design.md §3.
"""

from __future__ import annotations

import numpy as np

from harvest_bt.method.transforms import matrix_to_rotvec


def harvest_point_state(P_hat: np.ndarray, p_ee: np.ndarray, valid: bool, confidence: float) -> np.ndarray:
    """Eq. (9): e_t = [P̂ − p (3), P̂ (3), v (1), ĉ (1)] as float32 (8,), all in the base frame."""
    P_hat = np.asarray(P_hat, dtype=float)
    rel = P_hat - np.asarray(p_ee, dtype=float)
    return np.concatenate([rel, P_hat, [1.0 if valid else 0.0, confidence]]).astype(np.float32)


def ee_state(p: np.ndarray, R_or_rotvec: np.ndarray, g: float) -> np.ndarray:
    """x_t = [p (3), r (3), g (1)] as float32 (7,); r is the rotation vector of R_BE.

    ``R_or_rotvec`` is either the 3×3 rotation matrix R_BE or its rotation vector (3,).
    """
    rot = np.asarray(R_or_rotvec, dtype=float)
    if rot.shape == (3, 3):
        rot = matrix_to_rotvec(rot)
    elif rot.shape != (3,):
        raise ValueError(f"expected a 3x3 rotation matrix or a (3,) rotation vector, got shape {rot.shape}")
    return np.concatenate([np.asarray(p, dtype=float), rot, [g]]).astype(np.float32)
