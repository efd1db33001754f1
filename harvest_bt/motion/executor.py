"""The Motion driver over any joint-level Arm: ACT actions and straight-line moves through IK + Ruckig.

Pipeline of one control period (1/f s, f = 12 Hz): Cartesian target → IK (Pinocchio, warm-started) →
joint target → Ruckig (jerk-limited) → ``servo_rate / f`` joint setpoints streamed to the arm, each
one blocking for one servo period (the Arm contract). Interface semantics match ``MockMotion``:
``MotionStatus`` "done"/"running"/"failed", failure reasons starting with "IK failure: ..." for
unreachable poses, ``step_observers`` called after every control period.

Streaming reference. An action is applied to the previous *commanded target* pose, not to the
measured pose: the arm (and Ruckig) lag the targets by a fraction of a period, and adding each small
Δp to a lagging measurement would drop that lag from every step (the chunk would fall short). The
reference restarts from the forward kinematics of the last setpoint whenever the arm has come to rest
under our control (``stop()``), ends a move at the move's goal, and is re-read from the measured
joints when they disagree with the last setpoint by more than ``resync_tolerance`` (the arm was moved
by someone else, e.g. a sim reset).

Moves. ``start_move`` samples the straight line (linear position, slerp orientation, smooth speed
ramps) once per control period and solves IK for every sample before anything moves: an unreachable
goal or a line that leaves the arm's reach or joint limits fails up front, and a line that would need
joint speeds beyond the limits (near a singularity) is slowed down as a whole. ``step()`` then streams
one planned period per call; the last call streams on until Ruckig has settled at the goal.

Streaming velocity. Each joint target is given a target velocity and a minimum duration of one control
period, so a stream of targets flows instead of stopping at every one. For actions the velocity is the
change of joint targets × f (the policy's future is unknown). For moves, whose path is known, the
target velocity and acceleration are the path's own (twist and its derivative through the Jacobian),
so Ruckig reproduces the straight line to a fraction of a millimetre. The smoother clips both to what
the limits allow. The price: when an action stream ends without ``stop()``, Ruckig's state is still
moving at the stream's velocity, and the next action, move or ``stop()`` continues from it (smoothly).
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import NamedTuple

import numpy as np

from harvest_bt.interfaces import DONE, RUNNING, Arm, Gripper, MotionStatus
from harvest_bt.method.params import EXECUTION
from harvest_bt.method.transforms import apply_action, matrix_to_rotvec, rotvec_to_matrix

from .config import ArmLimits, load_arm
from .kinematics import ArmKinematics, IKResult
from .poses import ONE_OFF_RESTARTS
from .smoothing import JointSmoother


def _fmt(p: np.ndarray) -> list[float]:
    """A position for a failure reason, in mm-rounded metres."""
    return np.round(np.asarray(p, dtype=float), 3).tolist()


class _Line:
    """A straight-line Cartesian move: position linear, orientation slerp (geodesic), sampled per period.

    The path parameter s ∈ [0, 1] follows a speed profile that ramps up smoothly over ``ramp_time`` to
    the speed at which the TCP moves at ``speed`` (m/s) or turns at ``rot_speed`` (rad/s), whichever
    binds, cruises, and ramps down the same way at the end. Smooth ramps keep the joint-space jerk of
    the path within the limits, so Ruckig can follow the samples exactly instead of lagging and cutting
    corners in joint space (which leaves the line). The profile is stretched to a whole number ``n`` of
    control periods.
    """

    def __init__(self, start: np.ndarray, goal: np.ndarray, speed: float, rot_speed: float, ramp_time: float,
                 period: float) -> None:
        self.p0, self.dp = start[:3, 3].copy(), goal[:3, 3] - start[:3, 3]
        self.R0, self.dr = start[:3, :3].copy(), matrix_to_rotvec(start[:3, :3].T @ goal[:3, :3])
        self.goal, self.period = goal.copy(), period
        self.twist_per_s = np.concatenate([self.dp, self.R0 @ self.dr])  # d(pose)/ds, base axes
        distance, angle = math.sqrt(self.dp @ self.dp), math.sqrt(self.dr @ self.dr)
        cruise = min(speed / distance if distance > 0 else math.inf, rot_speed / angle if angle > 0 else math.inf)
        if math.isinf(cruise):  # already there: one period holding the goal
            self.n, self.ramp, self.cruise, self.duration, self.dt = 1, 0.0, 0.0, 0.0, period
            return
        accel = cruise / ramp_time  # mean acceleration of a ramp
        if cruise * ramp_time >= 1.0:  # too short to reach cruise speed: ramp up, then straight down
            cruise = math.sqrt(accel)
        self.ramp, self.cruise = cruise / accel, cruise
        self.duration = self.ramp + 1.0 / cruise
        self.n = max(1, math.ceil(self.duration / period - 1e-9))
        self.dt = self.duration / self.n  # profile time per control period (≤ period: slightly slower)

    def _ramp(self, t: float) -> tuple[float, float, float]:
        """s, ds/dt, d²s/dt² at time t into the ramp: the speed rises as (1 − cos) from 0 to cruise, so
        the acceleration starts and ends at zero (no jerk spike for Ruckig to smooth out)."""
        c, w = self.cruise, math.pi / self.ramp
        return 0.5 * c * (t - math.sin(w * t) / w), 0.5 * c * (1.0 - math.cos(w * t)), 0.5 * c * w * math.sin(w * t)

    def samples(self) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """For each of the ``n`` control periods: the pose at its end, and the TCP twist [v; ω] and its
        derivative there (base axes). The last sample is the goal, at rest."""
        scale = self.dt / self.period  # profile time per real time
        for k in range(1, self.n):
            t = k * self.dt
            if t < self.ramp:
                s, s_dot, s_ddot = self._ramp(t)
            elif t <= self.duration - self.ramp:
                s, s_dot, s_ddot = 0.5 * self.cruise * self.ramp + self.cruise * (t - self.ramp), self.cruise, 0.0
            else:
                s, s_dot, s_ddot = self._ramp(self.duration - t)
                s, s_ddot = 1.0 - s, -s_ddot
            T = np.eye(4)
            T[:3, :3] = self.R0 @ rotvec_to_matrix(s * self.dr)
            T[:3, 3] = self.p0 + s * self.dp
            yield T, (s_dot * scale) * self.twist_per_s, (s_ddot * scale * scale) * self.twist_per_s
        yield self.goal, np.zeros(6), np.zeros(6)


class _Waypoint(NamedTuple):
    """One control period of a planned move: the TCP pose and the joint state to be at when it ends."""

    T: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


class CartesianExecutor:
    """Implements the ``Motion`` protocol for an ``Arm`` + ``Gripper`` with the arm's URDF kinematics."""

    def __init__(self, kinematics: ArmKinematics, arm: Arm, gripper: Gripper, limits: ArmLimits, *,
                 named_poses: Mapping[str, np.ndarray], workspace: tuple[np.ndarray, np.ndarray],
                 named_configurations: Mapping[str, np.ndarray] | None = None,
                 control_rate: float = EXECUTION.control_rate, max_step_translation: float = 0.02, max_step_rotation: float = 0.15,
                 move_speed: float = 0.25, move_rot_speed: float = 1.0, move_ramp_time: float = 0.25,
                 resync_tolerance: float = 0.1) -> None:
        """``limits`` must be the kinematics' URDF limits plus arm.yaml's (``ArmLimits.from_config``).

        ``workspace`` is an axis-aligned box (lower, upper corners, base frame) for the TCP: action
        targets are clamped into it, move goals outside it fail. Speeds are m/s and rad/s, steps m
        and rad per action; moves ramp up to speed (and down) over ``move_ramp_time`` s.
        ``named_configurations`` are joint configurations whose poses are named too (e.g. "home"):
        a joint-space move to such a pose goes to that configuration, not to whatever IK finds.
        """
        positive = dict(control_rate=control_rate, max_step_translation=max_step_translation,
                        max_step_rotation=max_step_rotation, move_speed=move_speed, move_rot_speed=move_rot_speed,
                        move_ramp_time=move_ramp_time, resync_tolerance=resync_tolerance)
        for name, value in positive.items():
            if not value > 0:
                raise ValueError(f"{name} must be positive, got {value}")
        if list(arm.joint_names) != kinematics.joint_names:
            raise ValueError(f"arm joints {list(arm.joint_names)} differ from the URDF's {kinematics.joint_names}")
        if arm.servo_rate < control_rate:
            raise ValueError(f"control_rate {control_rate} exceeds the arm's servo_rate {arm.servo_rate}")
        lo, hi = (np.asarray(c, dtype=float).reshape(3) for c in workspace)
        if np.any(lo >= hi):
            raise ValueError(f"workspace lower corner {lo} is not below the upper corner {hi}")
        self.kinematics, self.arm, self.gripper, self.limits = kinematics, arm, gripper, limits
        self.control_rate = float(control_rate)
        self.workspace = (lo, hi)
        self.max_step_translation, self.max_step_rotation = max_step_translation, max_step_rotation
        self.move_speed, self.move_rot_speed, self.move_ramp_time = move_speed, move_rot_speed, move_ramp_time
        self.resync_tolerance = resync_tolerance
        self._named = {name: np.asarray(T, dtype=float).reshape(4, 4).copy() for name, T in named_poses.items()}
        self._named_q = {name: np.asarray(q, dtype=float).copy() for name, q in (named_configurations or {}).items()}
        self._named.update({name: kinematics.fk(q) for name, q in self._named_q.items()})
        self._joint_goal: np.ndarray | None = None  # the configuration of a joint-space move in progress
        self.step_observers: list[Callable[[], None]] = []
        # One control period in whole servo periods (the period actually run is servo_steps / servo_rate).
        self.servo_steps = max(1, round(arm.servo_rate / self.control_rate))
        self._period = self.servo_steps / arm.servo_rate
        self._smoother = JointSmoother(limits, 1.0 / arm.servo_rate)
        self.last_command: np.ndarray | None = None
        self._q_target: np.ndarray | None = None  # last joint target (the IK seed)
        self._ref: np.ndarray | None = None  # last commanded target pose (the action reference)
        self._plan: deque[_Waypoint] = deque()  # the rest of the current move
        # Seeds for telling an unreachable goal from a straight line that cannot get there (failures only).
        self._restart_seeds = np.random.default_rng(0).uniform(kinematics.lower, kinematics.upper,
                                                               (48, kinematics.nq))
        self.ik_time_s = 0.0
        self.ik_calls = 0
        self.ik_iterations = 0

    @classmethod
    def from_config(cls, arm: Arm, gripper: Gripper, arm_yaml: str | Path | None = None,
                    **kwargs) -> CartesianExecutor:
        """Kinematics and limits from ``arm.yaml`` (default: the shipped one) and its URDF, with its TCP and
        camera frames (:func:`~.config.load_arm`); arm.yaml's ``home``, when it names one, is the named
        configuration "home" unless ``named_configurations`` gives another.

        ``kwargs`` are those of ``__init__`` (``named_poses`` and ``workspace`` are required).
        """
        description = load_arm(arm_yaml)
        if description.config.home is not None:
            kwargs["named_configurations"] = {"home": description.home, **(kwargs.get("named_configurations") or {})}
        return cls(description.kinematics, arm, gripper, description.limits, **kwargs)

    # -- state -------------------------------------------------------------------------------------------

    def ee_pose(self) -> np.ndarray:
        """T_BE of the measured joints."""
        return self.kinematics.fk(self.arm.joint_positions())

    def camera_pose(self) -> np.ndarray:
        """T_BC of the measured joints (FK · hand-eye, eq. 6)."""
        return self.kinematics.camera_pose(self.arm.joint_positions())

    @property
    def target_pose(self) -> np.ndarray | None:
        """The last commanded TCP target (the reference the next action is applied to); None before any motion."""
        return None if self._ref is None else self._ref.copy()

    def reachable(self, pose: np.ndarray) -> bool:
        """Whether the TCP pose ``pose`` (4×4) lies in the workspace box and IK finds joints within
        the limits for it, from the measured joints and then from restarts, as a named pose is
        solved (nothing moves)."""
        pose = np.asarray(pose, float)
        if not self._in_workspace(pose[:3, 3]):
            return False
        return bool(self.kinematics.ik(pose, self.arm.joint_positions(), max_iter=200,
                                       restarts=ONE_OFF_RESTARTS).success)

    def _in_workspace(self, p: np.ndarray) -> bool:
        return bool(np.all(p >= self.workspace[0]) and np.all(p <= self.workspace[1]))

    def named_pose(self, name: str) -> np.ndarray:
        """A copy of the named pose (4×4); KeyError listing the known names."""
        if name not in self._named:
            raise KeyError(f"no named pose {name!r} (have: {', '.join(self._named) or 'none'})")
        return self._named[name].copy()

    def resync(self) -> None:
        """Forget the stream and restart, at rest, from the measured joints (call after the arm was moved
        behind the executor's back, e.g. a sim reset; ``execute_action``/``start_move`` also do it on
        their own when the measured joints are more than ``resync_tolerance`` from the last setpoint)."""
        self._plan.clear()
        self._smoother.reset(np.asarray(self.arm.joint_positions(), dtype=float))
        self.last_command = self._smoother.position.copy()
        self._rest_here()

    def _sync(self) -> None:
        """Resync on first use, or when the measured joints left the last setpoint."""
        if self.last_command is None or np.max(np.abs(self.arm.joint_positions() - self.last_command)) \
                > self.resync_tolerance:
            self.resync()

    def _rest_here(self) -> None:
        """Restart the stream from the last setpoint: it is the joint target and its pose the reference."""
        self._q_target = self.last_command.copy()
        self._ref = self.kinematics.fk(self.last_command)

    # -- servo streaming ---------------------------------------------------------------------------------

    def _ik(self, T: np.ndarray, seed: np.ndarray) -> IKResult:
        t0 = time.perf_counter()
        result = self.kinematics.ik(T, seed)
        self.ik_time_s += time.perf_counter() - t0
        self.ik_calls += 1
        self.ik_iterations += result.iterations
        return result

    def _period_of_setpoints(self) -> None:
        """Stream one control period of setpoints, then tell the observers."""
        for _ in range(self.servo_steps):
            q = self._smoother.step()[0]
            self.arm.command_joint_positions(q)
        self.last_command = q
        for observe in self.step_observers:
            observe()

    def _track(self, q_target: np.ndarray, qd_target: np.ndarray, qdd_target: np.ndarray | None = None) -> None:
        """Set the next joint target, to be reached with ``qd_target`` (and ``qdd_target``) at the end of one
        period, and run that period."""
        self._smoother.set_target(q_target, qd_target, qdd_target, min_duration=self._period)
        self._q_target = q_target
        self._period_of_setpoints()

    #: the longest a move may take to settle on its last target (s): past it the arm is braked
    MAX_SETTLE_S = 5.0

    def _settle(self) -> str | None:
        """Stream whole control periods until the smoother reports its target (or rest) reached;
        the reason, when it is not reached within :data:`MAX_SETTLE_S` or Ruckig fails (an endless
        stream of setpoints that never arrive would otherwise hang the tick)."""
        for _ in range(int(math.ceil(self.MAX_SETTLE_S * self.control_rate))):
            if self._smoother.reached:
                return None
            if self._smoother.failed:
                return f"trajectory generation failed ({self._smoother.failed})"
            self._period_of_setpoints()
        return None if self._smoother.reached else f"the arm did not settle within {self.MAX_SETTLE_S:g} s"

    # -- Motion protocol ---------------------------------------------------------------------------------

    def execute_action(self, action: np.ndarray) -> MotionStatus:
        """Apply one action [Δp, Δr, g] (docs/design.md §3) over one control period; no motion when it fails.

        Δp and Δr are clamped to the per-action steps, the target position into the workspace; a move in
        progress is abandoned (the stream continues from its last waypoint reached).
        """
        a = np.asarray(action, dtype=float)
        if a.shape != (7,) or not np.all(np.isfinite(a)):
            return MotionStatus("failed", f"rejected action {action!r}: not 7 finite numbers")
        self._plan.clear()
        self._joint_goal = None
        self._sync()
        a = a.copy()
        for part, limit in ((slice(0, 3), self.max_step_translation), (slice(3, 6), self.max_step_rotation)):
            norm = math.sqrt(a[part] @ a[part])
            if norm > limit:
                a[part] *= limit / norm
        T = apply_action(self._ref, a)
        np.clip(T[:3, 3], *self.workspace, out=T[:3, 3])
        result = self._ik(T, self._q_target)
        if not result.success:
            return MotionStatus("failed", f"IK failure: no joint solution for the TCP at {_fmt(T[:3, 3])} "
                                          f"(left {result.pos_error:.4f} m, {result.rot_error:.4f} rad)")
        self._track(result.q, (result.q - self._q_target) * self.control_rate)
        self._ref = T
        self.gripper.set_opening(min(max(float(a[6]), 0.0), 1.0))
        return DONE

    def start_move(self, goal: np.ndarray, path: str = "line") -> MotionStatus:
        """Plan a move from the current (commanded) pose to ``goal``; ``step()`` runs it.

        ``path="joint"`` goes there in joint space (Ruckig from the current joints to the goal's
        configuration: the named one if ``goal`` is a named configuration's pose, else IK warm-started
        from the current joints): the way to travel between distant poses (home, the bin) without
        crossing a singularity. ``path="line"`` (default) is a straight line: the whole line is solved up front (IK of every waypoint, warm-started along the line), so a
        goal outside the workspace or the arm's reach, or a line that runs into a joint limit on the
        way, fails here, before any motion. Where the line would need joint velocities or
        accelerations beyond 90 % of the limits (near a singularity), the whole move is slowed down
        until it does not: Ruckig can then follow it exactly, so the TCP stays on the line.
        """
        self._plan.clear()
        goal = np.asarray(goal, dtype=float)
        if goal.shape != (4, 4) or not np.all(np.isfinite(goal)) or not np.allclose(
                goal[:3, :3].T @ goal[:3, :3], np.eye(3), atol=1e-6):
            return MotionStatus("failed", "rejected goal: not a 4x4 rigid transform")
        p = goal[:3, 3]
        if not self._in_workspace(p):
            return MotionStatus("failed", f"IK failure: {_fmt(p)} is outside the workspace")
        if path not in ("line", "joint"):
            return MotionStatus("failed", f"rejected move: unknown path {path!r} (line, joint)")
        self._sync()
        self._joint_goal = None
        if path == "joint":
            return self._start_joint_move(goal)
        slowdown = 1.0
        for _ in range(4):
            plan = self._plan_line(goal, slowdown)
            if isinstance(plan, MotionStatus):
                return plan
            qd = np.max([np.abs(w.qd) for w in plan], axis=0) / (0.9 * self.limits.max_velocity)
            qdd = np.max([np.abs(w.qdd) for w in plan], axis=0) / (0.9 * self.limits.max_acceleration)
            excess = max(float(qd.max()), math.sqrt(float(qdd.max())))
            if excess <= 1.0:
                break
            slowdown *= excess * 1.05
        self._plan.extend(plan)
        return RUNNING

    def _plan_line(self, goal: np.ndarray, slowdown: float) -> list[_Waypoint] | MotionStatus:
        """The waypoints of the straight line to ``goal`` at speeds / ``slowdown``, or why there are none."""
        line = _Line(self._ref, goal, self.move_speed / slowdown, self.move_rot_speed / slowdown,
                     self.move_ramp_time * slowdown, self._period)
        q, plan = self._q_target, []
        for k, (T, twist, twist_dot) in enumerate(line.samples(), start=1):
            result = self._ik(T, q)
            if not result.success:
                p = goal[:3, 3]
                if not any(self.kinematics.ik(goal, seed, max_iter=100).success
                           for seed in (self._q_target, *self._restart_seeds)):
                    return MotionStatus("failed", f"IK failure: no joint solution found for the goal {_fmt(p)}")
                return MotionStatus("failed", f"IK failure: the straight line to {_fmt(p)} runs out of the arm's "
                                              f"reach or joint limits at {_fmt(T[:3, 3])} (waypoint {k}/{line.n})")
            q = result.q
            plan.append(_Waypoint(T, q, *self.kinematics.joint_motion(q, twist, twist_dot)))
        return plan

    def _start_joint_move(self, goal: np.ndarray) -> MotionStatus:
        named = next((q for name, q in self._named_q.items() if np.allclose(self._named[name], goal, atol=1e-9)), None)
        if named is None:
            result = self._ik(goal, self._q_target)
            if not result.success:
                return MotionStatus("failed", f"IK failure: no joint solution found for the goal {_fmt(goal[:3, 3])}")
            named = result.q
        self._joint_goal = named.copy()
        self._smoother.set_target(self._joint_goal)
        return RUNNING

    def step(self) -> MotionStatus:
        """One control period of the current move: RUNNING, DONE once settled at the goal."""
        if self._joint_goal is not None:
            self._period_of_setpoints()
            if self._smoother.failed:
                self._joint_goal = None
                return self._unsettled(f"trajectory generation failed ({self._smoother.failed})")
            if not self._smoother.reached:
                return RUNNING
            self._joint_goal = None
            self._rest_here()
            return DONE
        if not self._plan:
            return DONE
        waypoint = self._plan.popleft()
        self._track(waypoint.q, waypoint.qd, waypoint.qdd)
        self._ref = waypoint.T
        if self._plan:
            return RUNNING
        reason = self._settle()
        return DONE if reason is None else self._unsettled(reason)

    def _unsettled(self, reason: str) -> MotionStatus:
        """Brake to rest where the arm is and fail the move with ``reason``."""
        self._smoother.reset(self.last_command)
        self._rest_here()
        self.arm.stop()
        return MotionStatus("failed", f"move failed: {reason}; arm stopped")

    def hold(self) -> MotionStatus:
        """Keep the arm at the commanded target for one control period (time passes; observers are told).

        A moving arm (the end of an action stream) settles onto that target, jerk-limited; a move in
        progress is abandoned at its last waypoint.
        """
        self._plan.clear()
        if self._joint_goal is not None:  # hold where the joint move got to, not where it started
            self._joint_goal = None
            self._rest_here()
        self._sync()
        self._smoother.set_target(self._q_target)
        self._period_of_setpoints()
        return DONE

    def stop(self) -> None:
        """Brake to rest (jerk-limited, streamed), restart the stream there, and hold (``arm.stop()``)."""
        self._plan.clear()
        self._joint_goal = None
        if self.last_command is not None:
            if not self._smoother.at_rest:
                self._smoother.brake()
                self._settle()  # bounded: the arm is stopped below whatever it reports
            self._rest_here()
        self.arm.stop()
