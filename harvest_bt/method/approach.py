"""The approach convention: how the gripper comes at a fruit (docs/design.md §3 for the frames).

A fruit is approached horizontally along the radial line from the base z axis through its harvest
point P, fingers opening horizontally. The method (eq. 8's pre-grasp pose), the scripted
demonstrator, the layout generator's reach check, the referee and the query log all use these
three functions, so there is one convention:

- :func:`approach_axis`: the unit horizontal direction from the base z axis to P;
- :func:`grasp_orientation`: R_BE with the tool z along an axis and x_E down (fingers ±y_E horizontal);
- :func:`approach_frame`: (axis, sideways, up) at P, the frame hand offsets are reported in.
"""

from __future__ import annotations

import numpy as np

_DOWN = np.array([0.0, 0.0, -1.0])


def approach_axis(P: np.ndarray) -> np.ndarray:
    """Unit horizontal direction from the base z axis to ``P``: (P_x, P_y, 0)/‖(P_x, P_y)‖, x_B when
    P lies on the axis."""
    radial = np.array([P[0], P[1], 0.0])
    n = np.linalg.norm(radial)
    return radial / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])


def approach_frame(P: np.ndarray) -> np.ndarray:
    """3×3, rows: the approach axis at ``P``, the sideways direction z_B × axis, and up (axis × side)."""
    axis = approach_axis(np.asarray(P, dtype=float))
    side = np.cross([0.0, 0.0, 1.0], axis)
    return np.stack([axis, side, np.cross(axis, side)])


def grasp_orientation(axis: np.ndarray) -> np.ndarray:
    """R_BE with the tool z along ``axis`` and x_E down, so the fingers (±y_E) open horizontally and
    the wrist camera (mounted on the −x_E side of the hand) looks from above the gripper, image
    upright. For a horizontal axis this is the arm pitched forward from its zero pose with joint4 =
    joint6 = 0."""
    z = axis / np.linalg.norm(axis)
    x = _DOWN - z * (_DOWN @ z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])
