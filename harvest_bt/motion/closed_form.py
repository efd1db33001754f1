"""Closed-form forward and inverse kinematics of the harvest arm (6 DOF, spherical wrist).

The numbers come from the Pinocchio model of the URDF (:class:`~.kinematics.ArmKinematics`: joint
placements, the ``tcp`` frame, the hand–eye transform, the joint limits), so the arm has one
kinematic description; :meth:`ArmGeometry.from_kinematics` asserts the structure the closed form
assumes. :func:`arm_fk` equals Pinocchio's FK to ~1e-15 and every :func:`arm_ik_all` solution
reproduces the pose (tests/motion/test_motion_closed_form.py).

Why a closed form beside Pinocchio's numerical IK: speed and completeness where many poses are
checked. The layout generator tests reach at three poses of every fruit it tries (hundreds to
thousands per layout), and the home configuration is solved from its tcp pose without a seed. One
:func:`arm_ik` took 80 µs against 255 µs for :meth:`ArmKinematics.ik` from the home configuration
(medians over 2000 reachable canopy poses with the grasp orientation, one core of the 2-core
development machine), and it returns every branch (elbow up/down × wrist flip) deterministically,
with the limits shrunk by a margin, where the numerical IK returns the one its seed converges to.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .config import load_arm
from .kinematics import ArmKinematics

#: Joint axes the closed form assumes, joint1…joint6: yaw, pitch, pitch, roll, pitch, roll.
_EXPECTED_JOINTS = ("JointModelRZ", "JointModelRY", "JointModelRY", "JointModelRZ", "JointModelRY", "JointModelRZ")


@dataclass(frozen=True)
class ArmGeometry:
    """The harvest arm's kinematic numbers.

    Structure: joint1 yaw (z) at the base, joint2/joint3 pitch (y), joint4 roll (z), joint5 pitch
    (y), joint6 roll (z), each joint placed a pure z offset from the previous one; joints 4–6 form a
    spherical wrist centred at joint5. ``shoulder``: height of joint2 above the base;
    ``upper_arm``: joint2→joint3; ``forearm``: joint3→joint5; ``wrist_to_tcp``: joint5→tcp along the
    tool axis. ``T_EC``: the camera frame in the tcp frame (hand–eye calibration).
    ``lower``/``upper``: joint limits (rad).
    """

    shoulder: float
    upper_arm: float
    forearm: float
    wrist_to_tcp: float
    T_EC: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    joint_names: tuple[str, ...]

    @classmethod
    def from_kinematics(cls, kinematics: ArmKinematics) -> ArmGeometry:
        """Read the numbers off the Pinocchio model; ValueError when the arm is not the structure above."""
        model = kinematics.model
        where = f"arm {list(kinematics.joint_names)}"
        kinds = tuple(model.joints[i].shortname() for i in range(1, model.njoints))
        if kinds != _EXPECTED_JOINTS:
            raise ValueError(f"{where}: joint types {kinds} are not {_EXPECTED_JOINTS}; "
                             "the closed-form IK assumes them")
        if list(model.parents)[1:] != list(range(model.njoints - 1)):
            raise ValueError(f"{where}: the joints are not one serial chain; the closed-form IK assumes it")
        z = []
        for i, name in enumerate(kinematics.joint_names, start=1):
            z.append(_pure_z_offset(model.jointPlacements[i], f"{where}: {name} origin"))
        tcp = model.frames[model.getFrameId(kinematics.tcp_frame)]
        if tcp.parentJoint != model.njoints - 1:
            raise ValueError(f"{where}: frame {kinematics.tcp_frame!r} is not on the last joint's link")
        tcp_z = _pure_z_offset(tcp.placement, f"{where}: frame {kinematics.tcp_frame!r}")
        return cls(shoulder=z[0] + z[1], upper_arm=z[2], forearm=z[3] + z[4], wrist_to_tcp=z[5] + tcp_z,
                   T_EC=_frozen(kinematics.hand_eye), lower=_frozen(kinematics.lower),
                   upper=_frozen(kinematics.upper), joint_names=tuple(kinematics.joint_names))


def _pure_z_offset(placement, what: str) -> float:
    """The z of a placement that must be a pure z translation (no rotation); ValueError otherwise."""
    xyz = np.asarray(placement.translation, float)
    if abs(xyz[0]) > 1e-9 or abs(xyz[1]) > 1e-9 or np.abs(placement.rotation - np.eye(3)).max() > 1e-9:
        raise ValueError(f"{what} is not a pure z offset; the closed-form IK assumes it")
    return float(xyz[2])


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@lru_cache(maxsize=1)
def arm_geometry() -> ArmGeometry:
    """The shipped arm's geometry (``arm.yaml``'s URDF through Pinocchio), built once."""
    return ArmGeometry.from_kinematics(load_arm().kinematics)


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def arm_fk(q: Sequence[float], geometry: ArmGeometry | None = None) -> np.ndarray:
    """The tcp pose T_BE (4×4) at joint angles ``q`` (6)."""
    g = geometry or arm_geometry()
    q = np.asarray(q, float)
    R3 = _rz(q[0]) @ _ry(q[1] + q[2])
    elbow = np.array([0.0, 0.0, g.shoulder]) + _rz(q[0]) @ _ry(q[1]) @ np.array([0.0, 0.0, g.upper_arm])
    wrist = elbow + R3 @ np.array([0.0, 0.0, g.forearm])
    R = R3 @ _rz(q[3]) @ _ry(q[4]) @ _rz(q[5])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = wrist + R[:, 2] * g.wrist_to_tcp
    return T


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def arm_ik_all(position: Sequence[float], rotation: np.ndarray, geometry: ArmGeometry | None = None,
               margin: float = 0.0) -> list[np.ndarray]:
    """Every IK solution (elbow up/down × wrist flip) within the joint limits shrunk by ``margin``
    rad, for the tcp at ``position`` with orientation ``rotation`` (3×3, columns = tcp axes in B).
    Solutions with joint1 turned by π (reaching over the back) are not considered."""
    g = geometry or arm_geometry()
    p = np.asarray(position, float)
    R = np.asarray(rotation, float)
    w = p - g.wrist_to_tcp * R[:, 2]
    q1 = math.atan2(w[1], w[0]) if math.hypot(w[0], w[1]) > 1e-9 else 0.0
    rho = math.hypot(w[0], w[1])
    h = w[2] - g.shoulder
    a1, a2 = g.upper_arm, g.forearm
    c3 = (rho * rho + h * h - a1 * a1 - a2 * a2) / (2 * a1 * a2)
    if abs(c3) > 1.0:
        return []
    out = []
    for elbow in (1.0, -1.0):  # elbow up (q3 > 0) first
        q3 = elbow * math.acos(c3)
        q2 = math.atan2(rho, h) - math.atan2(a2 * math.sin(q3), a1 + a2 * math.cos(q3))
        R36 = (_rz(q1) @ _ry(q2 + q3)).T @ R
        s5 = math.hypot(R36[0, 2], R36[1, 2])
        c5 = R36[2, 2]
        if s5 < 1e-9:  # wrist singular: q4 + q6 fixed, share it as q4 = 0
            cands = [(0.0, 0.0 if c5 > 0 else math.pi, math.atan2(R36[1, 0], R36[0, 0]))]
        else:
            q5 = math.atan2(s5, c5)
            q4 = math.atan2(R36[1, 2], R36[0, 2])
            q6 = math.atan2(R36[2, 1], -R36[2, 0])
            cands = [(q4, q5, q6), (_wrap(q4 + math.pi), -q5, _wrap(q6 + math.pi))]
        for q4, q5, q6 in cands:
            q = np.array([q1, q2, q3, q4, q5, q6])
            if np.all(q >= g.lower + margin) and np.all(q <= g.upper - margin):
                out.append(q)
    return out


def arm_ik(position: Sequence[float], rotation: np.ndarray, geometry: ArmGeometry | None = None,
           q_ref: Sequence[float] | None = None, margin: float = 0.0) -> np.ndarray | None:
    """The IK solution nearest ``q_ref`` (default: elbow up, smallest wrist motion), or None when the
    pose is out of reach or every solution breaks a joint limit (shrunk by ``margin``)."""
    sols = arm_ik_all(position, rotation, geometry, margin)
    if not sols:
        return None
    if q_ref is None:
        return sols[0] if sols[0][2] > 0 else min(sols, key=lambda q: -q[2])
    q_ref = np.asarray(q_ref, float)
    return min(sols, key=lambda q: float(np.sum((q - q_ref) ** 2)))
