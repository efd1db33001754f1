"""Jerk-limited joint setpoints with Ruckig (docs/design.md §1: "Ruckig-smoothed Pinocchio IK").

:class:`JointSmoother` turns joint targets that arrive at the control rate (12 Hz) into setpoints at
the arm's servo rate, every one within the velocity (URDF), acceleration and jerk (arm.yaml) limits.
A new target may arrive at any time: Ruckig replans from the current state (position, velocity and
acceleration), so retargeting mid-motion never jumps.

Position limits: Ruckig 0.19's community version accepts ``min_position``/``max_position`` but does
not enforce them (only Ruckig Pro does; checked: a trajectory runs straight through them, no error).
So the smoother keeps motion inside the URDF limits itself: targets are clamped into the limits, a
target velocity pointing at a limit is reduced so the joint can still stop before it, and every
output position is clipped into the limits as the last guard (the clip never engages for targets
within limits unless a retarget reverses a fast joint right beside a limit).
"""

from __future__ import annotations

import numpy as np
import ruckig

from .config import ArmLimits


class JointSmoother:
    """One Ruckig online trajectory generator over all arm joints, stepped one servo period at a time.

    Trajectory durations stay continuous (Ruckig's default): rounding them up to whole servo periods
    (its Discrete mode) leaves a stream of targets with a constant lag that it never makes up.
    """

    def __init__(self, limits: ArmLimits, servo_dt: float) -> None:
        if servo_dt <= 0:
            raise ValueError(f"servo_dt must be positive, got {servo_dt}")
        self.limits = limits
        self.servo_dt = float(servo_dt)
        self.dof = len(limits.lower)
        self._ruckig = ruckig.Ruckig(self.dof, self.servo_dt)
        self._input = ruckig.InputParameter(self.dof)
        self._output = ruckig.OutputParameter(self.dof)
        self._input.max_velocity = limits.max_velocity
        self._input.max_acceleration = limits.max_acceleration
        self._input.max_jerk = limits.max_jerk
        self._zero = np.zeros(self.dof)
        self._v_cap, self._a_cap = 0.98 * limits.max_velocity, 0.9 * limits.max_acceleration
        self._a_sq_over_j = limits.max_acceleration**2 / limits.max_jerk
        self._result = ruckig.Result.Finished
        self.reset(0.5 * (limits.lower + limits.upper))

    def reset(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        """Start from joint state ``q`` (velocity ``qd``, default rest; acceleration 0), holding it as the target."""
        q = np.clip(np.asarray(q, dtype=float), self.limits.lower, self.limits.upper)
        qd = self._zero if qd is None else np.asarray(qd, dtype=float)
        inp = self._input
        inp.current_position, inp.current_velocity, inp.current_acceleration = q, qd, self._zero
        inp.control_interface = ruckig.ControlInterface.Position
        inp.target_position, inp.target_velocity, inp.target_acceleration = q, self._zero, self._zero
        inp.minimum_duration = None
        self._q = q
        self._qd = qd.copy()
        self._qdd = self._zero.copy()
        self._result = ruckig.Result.Finished if not np.any(qd) else ruckig.Result.Working

    def set_target(self, q_target: np.ndarray, qd_target: np.ndarray | None = None,
                   qdd_target: np.ndarray | None = None, min_duration: float | None = None) -> None:
        """Head for ``q_target`` (clamped into the limits), arriving with ``qd_target`` and ``qdd_target`` (default 0).

        ``qd_target`` is clipped to 98 % of the velocity limits and, for joints moving towards a limit,
        to what can still stop before it; ``qdd_target`` to 90 % of the acceleration limits and to
        half of what Ruckig accepts at that velocity (a²/(2·j_max) ≤ v_max − |v|). Targets right on
        those bounds make Ruckig's calculation fail, hence the margins. ``min_duration`` (s) stretches the
        trajectory to at least that long: streaming one target per control period with
        ``min_duration`` = the period makes each target be reached at the period's end instead of
        early (and then overshot).
        """
        lim = self.limits
        q_target = np.minimum(np.maximum(np.asarray(q_target, dtype=float), lim.lower), lim.upper)
        inp = self._input
        inp.control_interface = ruckig.ControlInterface.Position
        inp.target_position = q_target
        v = self._zero
        if qd_target is not None:
            v_up = np.minimum(self._v_cap, self._stoppable(lim.upper - q_target))
            v_down = np.minimum(self._v_cap, self._stoppable(q_target - lim.lower))
            v = np.minimum(np.maximum(np.asarray(qd_target, dtype=float), -v_down), v_up)
        inp.target_velocity = v
        a = self._zero
        if qdd_target is not None:
            a_max = np.minimum(self._a_cap, np.sqrt(lim.max_jerk * (lim.max_velocity - np.abs(v))))
            a = np.minimum(np.maximum(np.asarray(qdd_target, dtype=float), -a_max), a_max)
        inp.target_acceleration = a
        inp.minimum_duration = min_duration
        self._result = ruckig.Result.Working

    def _stoppable(self, distance: np.ndarray) -> np.ndarray:
        """The largest speed that can stop within ``distance``, from zero acceleration, jerk-limited.

        Stopping from v takes at most v²/(2a) + v·a/(2j) (a jerk ramp to a, constant a, a ramp back);
        this solves that for v per joint — a slight underestimate when a is never reached.
        """
        c = self._a_sq_over_j
        return 0.5 * (np.sqrt(c * c + 8.0 * self.limits.max_acceleration * distance) - c)

    def brake(self) -> None:
        """Decelerate to rest, jerk-limited, from the current state (Ruckig's velocity interface, target 0)."""
        inp = self._input
        inp.control_interface = ruckig.ControlInterface.Velocity
        inp.target_velocity, inp.target_acceleration = self._zero, self._zero
        inp.minimum_duration = None
        self._result = ruckig.Result.Working

    def step(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance one servo period; returns the new setpoint (q clipped into the limits, qd, qdd).

        Round-off velocities and accelerations (below 1e-9) are flushed to zero first: Ruckig's
        synchronisation fails on a state at its target that is "moving" at 1e-16 rad/s."""
        out, inp = self._output, self._input
        for name in ("current_velocity", "current_acceleration"):
            state = np.asarray(getattr(inp, name))
            if np.any(state) and np.all(np.abs(state) < 1e-9):
                setattr(inp, name, self._zero)
                # at the target, a changed input makes Ruckig plan anew, and with a minimum duration
                # that plan is never finished when round-off is flushed at every step (a livelock)
                if np.all(np.abs(np.asarray(inp.target_position) - np.asarray(inp.current_position)) < 1e-9):
                    inp.minimum_duration = None
        self._result = self._ruckig.update(inp, out)
        out.pass_to_input(self._input)
        q = np.array(out.new_position)
        np.maximum(q, self.limits.lower, out=q)
        np.minimum(q, self.limits.upper, out=q)
        self._q, self._qd, self._qdd = q, np.array(out.new_velocity), np.array(out.new_acceleration)
        return self._q, self._qd, self._qdd

    @property
    def position(self) -> np.ndarray:
        """The last setpoint's position (after :meth:`reset`, the reset position)."""
        return self._q

    @property
    def velocity(self) -> np.ndarray:
        """The last setpoint's velocity."""
        return self._qd

    @property
    def reached(self) -> bool:
        """The current target state (after :meth:`brake`: rest) has been reached."""
        return self._result == ruckig.Result.Finished

    @property
    def failed(self) -> str | None:
        """Ruckig's error of the last step (it then holds the state: the target is never reached), else None."""
        if self._result in (ruckig.Result.Working, ruckig.Result.Finished):
            return None
        return str(self._result).rsplit(".", 1)[-1]

    @property
    def at_rest(self) -> bool:
        """Velocity and acceleration are (numerically) zero."""
        return bool(np.all(np.abs(self._qd) < 1e-6) and np.all(np.abs(self._qdd) < 1e-6))
