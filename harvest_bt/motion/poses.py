"""Named configurations built from the home posture (docs/design.md §3).

The bin is reached by a joint-space move to a configuration, not by IK at run time: the home
posture turned about the base's vertical axis, its TCP put over the bin. Every arm harvest-bt
ships turns about the base with its first joint, so that joint turned is the IK's seed.
"""

from __future__ import annotations

import numpy as np

from harvest_bt.method.transforms import rotvec_to_matrix

from .kinematics import ArmKinematics

#: IK restarts for a solve made once rather than every servo period (a named pose, a reach check):
#: from rest, then random postures within the limits
ONE_OFF_RESTARTS = 8


def turned_configuration(kinematics: ArmKinematics, home: np.ndarray, position, yaw: float,
                         what: str = "position") -> np.ndarray:
    """Joints putting the TCP at ``position`` (base frame, m) in the ``home`` posture turned by ``yaw``
    (rad) about the base z axis. ValueError naming ``what`` when the arm cannot reach it."""
    seed = np.asarray(home, float).copy()
    seed[0] += yaw
    T = kinematics.fk(home)
    T[:3, :3] = rotvec_to_matrix(np.array([0.0, 0.0, yaw])) @ T[:3, :3]
    T[:3, 3] = np.asarray(position, float)
    result = kinematics.ik(T, seed, max_iter=200, restarts=ONE_OFF_RESTARTS)
    if not result.success:
        raise ValueError(f"{what} {np.round(np.asarray(position, float), 3).tolist()} is out of the arm's reach "
                         f"(closest: {result.pos_error * 1000:.0f} mm away)")
    return result.q
