"""The home (observation) pose of the simulated robot: where it looks at the tree from.

The tcp sits at :data:`HOME_TCP_POSITION` = (0.35, 0, 0.55) in B, in front of the base, approach
axis z_E = +x_B, fingers opening along ±y_B (horizontal), x_E = −z_B: the grasp orientation of
:func:`harvest_bt.method.approach.grasp_orientation` for +x_B, the only horizontal approach within
the joint limits. The camera sits 5 cm above the tcp, image upright. From there, on the 0.35 m
pedestal, the wrist is bent (joint5 ≈ −1.0), well away from the wrist singularity, and 24 of the 25
preset fruits are in view. :func:`home_q` is the joint configuration (closed-form IK of the URDF's
arm, elbow up), solved on first use; the world starts there and the sim profile names it ``home``.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from harvest_bt.method.approach import grasp_orientation
from harvest_bt.motion.closed_form import arm_geometry, arm_ik

#: The home tcp position in B (m).
HOME_TCP_POSITION = np.array([0.35, 0.0, 0.55])
HOME_TCP_POSITION.setflags(write=False)
#: The home tcp orientation R_BE: tool z along +x_B, x_E = −z_B.
HOME_TCP_ROTATION = grasp_orientation(np.array([1.0, 0.0, 0.0]))
HOME_TCP_ROTATION.setflags(write=False)


def home_tcp_pose() -> np.ndarray:
    """T_BE (4×4) at the home pose."""
    T = np.eye(4)
    T[:3, :3] = HOME_TCP_ROTATION
    T[:3, 3] = HOME_TCP_POSITION
    return T


def home_camera_pose() -> np.ndarray:
    """T_BC (4×4) of the optical frame at the home pose: the tcp pose times the URDF's hand–eye
    transform."""
    return home_tcp_pose() @ arm_geometry().T_EC


@lru_cache(maxsize=1)
def home_q() -> np.ndarray:
    """The home joint configuration (6, read-only), solved once; RuntimeError when the home pose is
    out of the arm's reach (only with an edited URDF)."""
    q = arm_ik(HOME_TCP_POSITION, HOME_TCP_ROTATION)
    if q is None:
        raise RuntimeError(f"the home tcp pose {HOME_TCP_POSITION} is out of the arm's reach")
    q.setflags(write=False)
    return q
