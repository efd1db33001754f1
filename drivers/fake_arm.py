"""A fake arm adapter: the :class:`~harvest_bt.interfaces.Arm` contract of a joint-position servo, checked.

What a robot's own controller does with the setpoints harvest-bt streams, minus the hardware: it
follows every setpoint exactly, one per servo period (advancing the run's clock by 1/servo_rate), and
checks it against the arm's limits the way a controller raises a protective stop. A setpoint outside
the URDF's position limits, or one whose finite-difference velocity, acceleration or jerk exceeds
the limits of ``arm.yaml`` (by more than ``tolerance``, relative), raises :class:`ArmLimitError`
with the joint and the figure; ``strict=False`` only counts them. :attr:`peak` keeps the largest
fraction of each limit used, so a test can say how close the stream came.

It is the adapter of the ``arm`` profile's fake mode (:mod:`harvest_bt.drivers.arm_profile`), with
which the harvest tree's motion runs on any arm's URDF before a robot is connected.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from harvest_bt.motion.config import ArmLimits


class ArmLimitError(RuntimeError):
    """A setpoint the arm's controller would refuse (a protective stop); one line naming joint and limit."""


class FakeArm:
    """Joint positions that follow the setpoints exactly, one servo period each, with the limits checked.

    ``clock`` (optional) has ``advance(dt)``: it moves by one servo period per setpoint, the time a
    real arm's ``command_joint_positions`` blocks for.
    """

    def __init__(self, joint_names: list[str], limits: ArmLimits, q0: np.ndarray, servo_rate: float,
                 clock=None, strict: bool = True, tolerance: float = 0.01) -> None:
        if not servo_rate > 0:
            raise ValueError(f"servo_rate must be positive, got {servo_rate}")
        q0 = np.asarray(q0, float)
        if q0.shape != (len(joint_names),):
            raise ValueError(f"q0 has {q0.size} values for {len(joint_names)} joints")
        self.joint_names = list(joint_names)
        self.servo_rate = float(servo_rate)
        self.limits, self.clock, self.strict, self.tolerance = limits, clock, strict, tolerance
        bounded = np.isfinite(limits.lower) & np.isfinite(limits.upper)
        self._middle = np.where(bounded, (limits.upper + limits.lower) / 2, 0.0)
        self._half = np.where(bounded, (limits.upper - limits.lower) / 2, np.inf)  # unbounded: ratio 0
        self._history: deque[np.ndarray] = deque([q0.copy()] * 4, maxlen=4)
        self.setpoints = 0
        self.violations: list[str] = []
        #: the largest |value| / limit seen per quantity (position: distance into the range from its
        #: middle, 1 at a limit), over every setpoint so far
        self.peak = {"position": 0.0, "velocity": 0.0, "acceleration": 0.0, "jerk": 0.0}
        self.stopped = False

    def joint_positions(self) -> np.ndarray:
        return self._history[-1].copy()

    def joint_velocities(self) -> np.ndarray:
        return (self._history[-1] - self._history[-2]) * self.servo_rate

    def command_joint_positions(self, q: np.ndarray) -> None:
        q = np.asarray(q, float)
        if q.shape != self._history[-1].shape or not np.all(np.isfinite(q)):
            self._refuse(f"setpoint {q!r} is not {len(self.joint_names)} finite joint positions")
        h = self._history
        rate = self.servo_rate
        v = (q - h[-1]) * rate
        a = (q - 2 * h[-1] + h[-2]) * rate ** 2
        j = (q - 3 * h[-1] + 3 * h[-2] - h[-3]) * rate ** 3
        lim = self.limits
        self._check("position", np.abs(q - self._middle) / self._half, q, "rad")
        self._check("velocity", np.abs(v) / lim.max_velocity, v, "rad/s")
        self._check("acceleration", np.abs(a) / lim.max_acceleration, a, "rad/s²")
        self._check("jerk", np.abs(j) / lim.max_jerk, j, "rad/s³")
        h.append(q.copy())
        self.setpoints += 1
        self.stopped = False
        if self.clock is not None:
            self.clock.advance(1.0 / rate)

    def _check(self, quantity: str, ratio: np.ndarray, value: np.ndarray, unit: str) -> None:
        worst = int(np.argmax(ratio))
        self.peak[quantity] = max(self.peak[quantity], float(ratio[worst]))
        allowed = 1.0 + (1e-9 if quantity == "position" else self.tolerance)
        if ratio[worst] > allowed:
            self._refuse(f"setpoint {self.setpoints}: joint {self.joint_names[worst]} {quantity} "
                         f"{value[worst]:.4g} {unit} is {ratio[worst]:.3g}× its limit")

    def _refuse(self, message: str) -> None:
        self.violations.append(message)
        if self.strict:
            raise ArmLimitError(f"protective stop: {message}")

    def stop(self) -> None:
        """Hold the last setpoint (a real controller's stop after the executor has braked)."""
        self._history.extend([self._history[-1].copy()] * 3)
        self.stopped = True
