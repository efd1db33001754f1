"""Forward kinematics, Jacobian and IK of the arm, from its URDF through Pinocchio (docs/design.md §3, eq. 6).

The URDF also carries the gripper fingers; they do not move the TCP or the camera, so the model is
reduced to the arm joints (fingers locked at their neutral position). One :class:`pinocchio.Data` is
allocated per instance and reused by every call, which keeps a warm-started IK in the tens of µs —
and makes an instance not thread-safe (give each thread its own). :func:`gripper_joints` reads
the gripper's joints from the same URDF (for the simulated canopy's finger drive).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dposv

from .config import DEFAULT_CAMERA_FRAME, DEFAULT_TCP_FRAME
from .hand_eye import HandEye


#: the camera frame added to the model for a hand–eye transform given as numbers (arm.yaml ``hand_eye``)
HAND_EYE_FRAME = "hand_eye_camera"

#: a redundant arm's null-space pull fades out below this TCP position error (m), see ArmKinematics.ik
POSTURE_FADE_M = 0.01


@dataclass(frozen=True)
class IKResult:
    """Outcome of :meth:`ArmKinematics.ik`: the last iterate and its remaining error to the goal.

    ``pos_error`` is the TCP position error (m), ``rot_error`` the angle of the remaining rotation
    (rad); ``success`` is both within tolerance. ``q`` always lies within the joint limits.
    """

    q: np.ndarray
    success: bool
    pos_error: float
    rot_error: float
    iterations: int


class ArmKinematics:
    """Kinematics of the arm joints, with the TCP frame E and the camera frame C (OpenCV convention)."""

    def __init__(self, model: pin.Model, tcp_frame: str = DEFAULT_TCP_FRAME,
                 camera_frame: str = DEFAULT_CAMERA_FRAME) -> None:
        """Wrap a Pinocchio model whose joints are exactly the arm joints (1 DOF each, revolute or prismatic)."""
        if model.nq != model.nv or model.nq != model.njoints - 1:
            raise ValueError(f"every joint of the model must have one DOF (nq={model.nq}, nv={model.nv}, "
                             f"joints={model.njoints - 1})")
        for frame in (tcp_frame, camera_frame):
            if not model.existFrame(frame):
                raise ValueError(f"the URDF has no frame {frame!r}")
        self.model = model
        self.data = model.createData()
        self.tcp_frame, self.camera_frame = tcp_frame, camera_frame
        self.joint_names: list[str] = list(model.names)[1:]
        self.nq: int = model.nq
        self.lower: np.ndarray = model.lowerPositionLimit.copy()
        self.upper: np.ndarray = model.upperPositionLimit.copy()
        self.velocity_limits: np.ndarray = model.velocityLimit.copy()
        self._tcp = model.getFrameId(tcp_frame)
        self._camera = model.getFrameId(camera_frame)
        tcp, cam = model.frames[self._tcp], model.frames[self._camera]
        if tcp.parentJoint != cam.parentJoint:
            raise ValueError(f"frames {tcp_frame!r} and {camera_frame!r} are not on the same link: "
                             "no constant hand-eye")
        self._T_EC = (tcp.placement.inverse() * cam.placement).homogeneous
        self._eye6 = np.eye(6)          # damping of the 6×6 J Jᵀ (the task is 6-D whatever nq is)
        self._zero = np.zeros(self.nq)
        #: the posture a redundant arm's null space is pulled towards: mid-range of every joint
        self.rest: np.ndarray = np.where(np.isfinite(self.lower) & np.isfinite(self.upper),
                                         (self.lower + self.upper) / 2, 0.0)

    @classmethod
    def from_urdf(cls, urdf_path: str | Path, arm_joints: list[str], tcp_frame: str = DEFAULT_TCP_FRAME,
                  camera_frame: str | None = DEFAULT_CAMERA_FRAME, hand_eye: HandEye | None = None) -> ArmKinematics:
        """Build from a URDF, keeping ``arm_joints`` (in URDF order) and locking every other joint at neutral.

        With ``hand_eye`` (a calibration given as numbers) the camera is a frame :data:`HAND_EYE_FRAME`
        added at ``hand_eye.T`` from its parent frame (the TCP frame when it names none), and
        ``camera_frame`` must be None."""
        if (hand_eye is None) == (camera_frame is None):
            raise ValueError("give the camera as a URDF frame or as a hand-eye transform, exactly one")
        full = _parse_urdf(urdf_path)
        names = list(full.names)[1:]
        missing = [j for j in arm_joints if j not in names]
        if missing:
            raise ValueError(f"{urdf_path}: no joint(s) {missing} (has {names})")
        kept = [j for j in names if j in arm_joints]
        if kept != list(arm_joints):
            raise ValueError(f"{urdf_path}: arm_joints {list(arm_joints)} are not in URDF order {kept}")
        lock = [full.getJointId(j) for j in names if j not in arm_joints]
        model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
        if hand_eye is not None:
            parent = hand_eye.parent or tcp_frame
            if not model.existFrame(parent):
                raise ValueError(f"the URDF has no frame {parent!r} (hand_eye.parent)")
            parent_id = model.getFrameId(parent)
            frame = model.frames[parent_id]
            model.addFrame(pin.Frame(HAND_EYE_FRAME, frame.parentJoint, parent_id,
                                     frame.placement * pin.SE3(hand_eye.T), pin.FrameType.OP_FRAME))
            camera_frame = HAND_EYE_FRAME
        return cls(model, tcp_frame, camera_frame)

    @property
    def hand_eye(self) -> np.ndarray:
        """T_EC: the camera frame C in the TCP frame E (4×4), constant."""
        return self._T_EC.copy()

    def _placement(self, q: np.ndarray, frame: int) -> pin.SE3:
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, frame)

    def fk(self, q: np.ndarray) -> np.ndarray:
        """T_BE(q): the TCP pose in the base frame (4×4)."""
        return self._placement(np.asarray(q, dtype=float), self._tcp).homogeneous

    def camera_pose(self, q: np.ndarray) -> np.ndarray:
        """T_BC(q) = T_BE(q) · T_EC: the camera pose in the base frame (4×4), eq. (6)."""
        return self._placement(np.asarray(q, dtype=float), self._camera).homogeneous

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """6×n Jacobian of the TCP, rows [v; ω]: TCP-origin velocity and angular velocity, both in base axes.

        This is Pinocchio's LOCAL_WORLD_ALIGNED convention, the one of the action (Δp and Δr in B):
        for a small dq, Δp ≈ J[:3] dq and Δr ≈ J[3:] dq.
        """
        return pin.computeFrameJacobian(self.model, self.data, np.asarray(q, dtype=float), self._tcp,
                                        pin.LOCAL_WORLD_ALIGNED)

    def joint_motion(self, q: np.ndarray, twist: np.ndarray, twist_dot: np.ndarray,
                     damping: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
        """Joint velocity and acceleration that move the TCP with ``twist`` = [v; ω] and its derivative
        ``twist_dot`` = [a; α] (base axes, as :meth:`jacobian`; a is the classical acceleration p̈).

        qd = J⁺ twist and qdd = J⁺ (twist_dot − J̇ qd), with J⁺ = Jᵀ (J Jᵀ + λI)⁻¹ (damped least
        squares: bounded near singularities); J̇ qd is the TCP's acceleration at qdd = 0.
        """
        if damping <= 0:
            raise ValueError(f"damping must be positive, got {damping}")
        J = self.jacobian(q)
        A = J @ J.T + damping * self._eye6
        _, x, info = dposv(A, np.asarray(twist, dtype=float))
        if info:
            raise np.linalg.LinAlgError(f"J Jᵀ + λI is not positive definite at q={q}")
        qd = J.T @ x
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float), qd, self._zero)
        drift = pin.getFrameClassicalAcceleration(self.model, self.data, self._tcp, pin.LOCAL_WORLD_ALIGNED).vector
        _, x, _ = dposv(A, np.asarray(twist_dot, dtype=float) - drift)
        return qd, J.T @ x

    def ik(self, T_goal: np.ndarray, q_seed: np.ndarray, max_iter: int = 50, tol_pos: float = 1e-4,
           tol_rot: float = 1e-3, damping: float = 1e-4, step_limit: float = 0.2, restarts: int = 0,
           posture_gain: float = 0.0) -> IKResult:
        """TCP pose ``T_goal`` (4×4, base frame) → joint positions, by damped least squares from ``q_seed``.

        The error is e = log6(T(q)⁻¹ T_goal), the twist from the current TCP pose to the goal in the
        TCP frame. Each iteration solves J_e dq = e with J_e = Jlog6 · J_local (the exact derivative of
        e, so convergence is quadratic near the solution) in damped form dq = J_eᵀ (J_e J_eᵀ + λI)⁻¹ e,
        scales dq so no joint moves more than ``step_limit`` rad, and clamps the iterate into the joint
        limits. An arm of 6 joints has no null space for a 6-D task: clamping is its whole limit
        treatment. A redundant arm (more joints) takes a joint at its limit out of the step it would
        push past and solves with the others; with ``posture_gain`` > 0 it also moves in the null
        space of J_e towards :attr:`rest` (mid-range), that share of the way per iteration, fading
        below :data:`POSTURE_FADE_M` of position error — off by default, as it costs a little
        convergence. ``restarts`` > 0: when the solve from ``q_seed``
        fails, it is tried again from :attr:`rest` and then from seeded random postures within the
        limits; the first success (else the closest) is returned (200 random reachable poses from
        home, 200 iterations: UR5 75 % plain, 99.5 % with 16 restarts; Panda 63 % and 100 %;
        benchmarks/bench_ik.py). Never raises for an unreachable
        goal.
        """
        if damping <= 0:
            raise ValueError(f"damping must be positive, got {damping}")
        best = self._solve(T_goal, q_seed, max_iter, tol_pos, tol_rot, damping, step_limit, posture_gain)
        rng = np.random.default_rng(0)  # the same restarts for the same goal: reproducible runs
        low = np.where(np.isfinite(self.lower), self.lower, -math.pi)
        high = np.where(np.isfinite(self.upper), self.upper, math.pi)
        for attempt in range(int(restarts)):
            if best.success:
                break
            seed = self.rest if attempt == 0 else rng.uniform(low, high)
            result = self._solve(T_goal, seed, max_iter, tol_pos, tol_rot, damping, step_limit, posture_gain)
            if result.success or result.pos_error + result.rot_error < best.pos_error + best.rot_error:
                best = result
        return best

    def _solve(self, T_goal: np.ndarray, q_seed: np.ndarray, max_iter: int, tol_pos: float, tol_rot: float,
               damping: float, step_limit: float, posture_gain: float) -> IKResult:
        """One damped-least-squares solve from ``q_seed`` (:meth:`ik`)."""
        model, data, frame = self.model, self.data, self._tcp
        goal = pin.SE3(np.asarray(T_goal, dtype=float))
        goal_p = goal.translation
        q = np.minimum(np.maximum(np.asarray(q_seed, dtype=float), self.lower), self.upper)
        damp = damping * self._eye6
        redundant = self.nq > 6
        pos_err = rot_err = math.inf
        for it in range(max_iter + 1):
            pin.forwardKinematics(model, data, q)
            current = pin.updateFramePlacement(model, data, frame)
            d = goal_p - current.translation
            pos_err = math.sqrt(d @ d)
            to_goal = current.actInv(goal)
            err = pin.log6(to_goal).vector
            rot_err = math.sqrt(err[3:] @ err[3:])
            if (pos_err <= tol_pos and rot_err <= tol_rot) or it == max_iter:
                break
            J = pin.Jlog6(to_goal.inverse()) @ pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL)
            _, x, info = dposv(J @ J.T + damp, err)  # LAPACK Cholesky solve: 1 µs vs 5 for np.linalg.solve
            if info:
                break
            dq = J.T @ x
            if redundant:
                dq, J = self._free_limited(q, J, dq, err, damp)
                if posture_gain:  # (I − J⁺J) pulls towards rest without moving the TCP (to first order),
                    # fading with the task error so that the last iterations converge undisturbed
                    _, y, _ = dposv(J @ J.T + damp, J @ (self.rest - q))
                    fade = min(1.0, pos_err / POSTURE_FADE_M)
                    dq += posture_gain * fade * ((self.rest - q) - J.T @ y) * J.any(axis=0)
            biggest = np.abs(dq).max()
            if biggest > step_limit:
                dq *= step_limit / biggest
            q += dq
            np.maximum(q, self.lower, out=q)
            np.minimum(q, self.upper, out=q)
        return IKResult(q=q, success=pos_err <= tol_pos and rot_err <= tol_rot, pos_error=pos_err,
                        rot_error=rot_err, iterations=it)

    def _free_limited(self, q: np.ndarray, J: np.ndarray, dq: np.ndarray, err: np.ndarray,
                      damp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A redundant arm's step with the joints at a limit that it would push past taken out of J and
        the rest re-solved (up to 3 rounds): the other joints still span the 6-D task, where clamping
        alone would stall. Returns the step and the Jacobian with those columns zeroed."""
        free = np.ones(self.nq, dtype=bool)
        for _ in range(3):
            blocked = free & (((q <= self.lower) & (dq < 0)) | ((q >= self.upper) & (dq > 0)))
            if not blocked.any():
                break
            free &= ~blocked
            J = J * free
            _, x, info = dposv(J @ J.T + damp, err)
            if info:
                break
            dq = J.T @ x
        return dq, J


def _parse_urdf(urdf_path: str | Path) -> pin.Model:
    try:
        return pin.buildModelFromUrdf(str(urdf_path))
    except (RuntimeError, ValueError) as exc:
        raise ValueError(f"{urdf_path} cannot be read as a URDF ({str(exc).strip().splitlines()[0]})") from exc


def urdf_frames(urdf_path: str | Path) -> list[str]:
    """The names of every frame (links and joints) of a URDF, as Pinocchio reads it."""
    return [frame.name for frame in _parse_urdf(urdf_path).frames]


def urdf_joint_names(urdf_path: str | Path) -> list[str]:
    """The movable joints of a URDF (fixed joints are not joints to Pinocchio)."""
    return list(_parse_urdf(urdf_path).names)[1:]


@dataclass(frozen=True)
class GripperJoints:
    """The gripper joint of a URDF: its velocity limit (m/s or rad/s) and the joints that ``<mimic>``
    it, {name: (multiplier, offset)} (q = offset + multiplier · q_gripper)."""

    joint: str
    velocity_limit: float
    mimics: Mapping[str, tuple[float, float]]


def gripper_joints(urdf_path: str | Path, gripper_joint: str) -> GripperJoints:
    """Read :class:`GripperJoints` from the URDF through Pinocchio (``mimic`` parsing on).

    ValueError when the URDF has no such joint or gives it no positive velocity limit.
    """
    model = pin.buildModelFromUrdf(str(urdf_path), mimic=True)
    if not model.existJointName(gripper_joint):
        raise ValueError(f"{urdf_path}: no joint {gripper_joint!r} (has {list(model.names)[1:]})")
    jid = model.getJointId(gripper_joint)
    vmax = float(model.velocityLimit[model.joints[jid].idx_v])
    if not (math.isfinite(vmax) and vmax > 0):
        raise ValueError(f"{urdf_path}: joint {gripper_joint!r} has no positive velocity limit (got {vmax})")
    mimics = {}
    for mimicking, mimicked in zip(model.mimicking_joints, model.mimicked_joints):
        if mimicked == jid:
            joint = model.joints[mimicking].extract()
            mimics[model.names[mimicking]] = (float(joint.scaling), float(joint.offset))
    return GripperJoints(joint=gripper_joint, velocity_limit=vmax, mimics=mimics)
