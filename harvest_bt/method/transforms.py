"""SE(3) and rotation-vector helpers (docs/design.md §3), thin wrappers around scipy's ``Rotation``.

Poses are 4×4 homogeneous matrices; orientations are rotation vectors (axis × angle, radians) as in
the end-effector state x_t and the action a (paper §III-A).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def rotvec_to_matrix(r: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) → 3×3 rotation matrix, R = Exp(r)."""
    return Rotation.from_rotvec(np.asarray(r, dtype=float)).as_matrix()


def matrix_to_rotvec(R: np.ndarray) -> np.ndarray:
    """3×3 rotation matrix → rotation vector (3,), r = Log(R), angle in [0, π]."""
    return Rotation.from_matrix(np.asarray(R, dtype=float)).as_rotvec()


def pose_to_matrix(p: np.ndarray, rotvec: np.ndarray) -> np.ndarray:
    """Position (3,) and rotation vector (3,) → 4×4 homogeneous transform."""
    T = np.eye(4)
    T[:3, :3] = rotvec_to_matrix(rotvec)
    T[:3, 3] = np.asarray(p, dtype=float)
    return T


def matrix_to_pose(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """4×4 homogeneous transform → (position (3,), rotation vector (3,))."""
    T = np.asarray(T, dtype=float)
    return T[:3, 3].copy(), matrix_to_rotvec(T[:3, :3])


def apply_action(T: np.ndarray, action7: np.ndarray) -> np.ndarray:
    """Apply one action a = [Δp, Δr, g] (paper §III-A) to the end-effector pose T_BE (docs/design.md §3).

    Both increments are expressed in the base frame B: p' = p + Δp and R' = Exp(Δr)·R (left
    multiplication). The gripper target g does not touch the pose and is ignored here.
    """
    T = np.asarray(T, dtype=float)
    a = np.asarray(action7, dtype=float)
    out = np.eye(4)
    out[:3, :3] = rotvec_to_matrix(a[3:6]) @ T[:3, :3]
    out[:3, 3] = T[:3, 3] + a[:3]
    return out
