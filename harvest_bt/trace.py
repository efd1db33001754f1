"""The per-control-step trace of a run (``trace.npz``): what the arm did and what it was aiming at.

Recorded after every control period (the motion driver's ``step_observers``): time, measured and
commanded joint positions and velocities, the end-effector pose, the gripper opening, the held
target P̂ with its ground-truth id, and e_t. The arm's joint limits are stored beside, so a check
(``check_limits``) can prove from the file alone that no limit was exceeded.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import py_trees

from harvest_bt import blackboard as bbk


class TraceRecorder:
    """Collects one row per control period; ``save`` writes ``trace.npz``."""

    def __init__(self, drivers: Any) -> None:
        self.drivers = drivers
        self.reader = py_trees.blackboard.Client(name="harvest-bt-trace")
        for key in (bbk.P_HAT, bbk.E_T, bbk.SOURCE_ID):
            self.reader.register_key(key=key, access=py_trees.common.Access.READ)
        self.rows: dict[str, list] = {k: [] for k in ("t", "q", "q_cmd", "qd", "ee_pose", "gripper", "P_hat",
                                                      "e_t", "target_id")}

    def _get(self, key: str, default: Any) -> Any:
        return self.reader.get(key) if self.reader.exists(key) else default

    def __call__(self) -> None:
        d = self.drivers
        q = np.asarray(d.arm.joint_positions(), float)
        self.rows["t"].append(float(d.clock.now()))
        self.rows["q"].append(q)
        commanded = getattr(d.motion, "last_command", None)  # the executor's last setpoint, if it keeps one
        self.rows["q_cmd"].append(q if commanded is None else np.asarray(commanded, float))
        self.rows["qd"].append(np.asarray(d.arm.joint_velocities(), float))
        self.rows["ee_pose"].append(np.asarray(d.motion.ee_pose(), float))
        self.rows["gripper"].append(float(d.gripper.opening()))
        P_hat = self._get(bbk.P_HAT, None)
        self.rows["P_hat"].append(np.full(3, np.nan) if P_hat is None else np.asarray(P_hat, float))
        e_t = self._get(bbk.E_T, None)
        self.rows["e_t"].append(np.full(8, np.nan) if e_t is None else np.asarray(e_t, float))
        target = self._get(bbk.SOURCE_ID, None)
        self.rows["target_id"].append(-1 if target is None else int(target))

    def arrays(self) -> dict[str, np.ndarray]:
        """The trace as the arrays of trace.npz (with the arm's limits, for :func:`check_limits`)."""
        arrays = {k: np.asarray(v) for k, v in self.rows.items()}
        kinematics = getattr(self.drivers.motion, "kinematics", None)
        if kinematics is not None:
            arrays.update(q_lower=np.asarray(kinematics.lower), q_upper=np.asarray(kinematics.upper),
                          qd_max=np.asarray(kinematics.velocity_limits),
                          joint_names=np.asarray(kinematics.joint_names))
        return arrays


def check_limits(trace: dict[str, np.ndarray], position_tolerance: float = 1e-6,
                 velocity_tolerance: float = 1e-3) -> list[str]:
    """Every joint-limit and velocity-limit violation in a trace, as readable lines (empty: none)."""
    problems = []
    names = [str(n) for n in trace["joint_names"]]
    for key in ("q", "q_cmd"):
        below = trace[key] < trace["q_lower"] - position_tolerance
        above = trace[key] > trace["q_upper"] + position_tolerance
        for i, j in zip(*np.nonzero(below | above)):
            problems.append(f"{key}[{names[j]}] = {trace[key][i, j]:.4f} outside "
                            f"[{trace['q_lower'][j]:.4f}, {trace['q_upper'][j]:.4f}] at t = {trace['t'][i]:.3f} s")
    fast = np.abs(trace["qd"]) > trace["qd_max"] * (1 + velocity_tolerance)
    for i, j in zip(*np.nonzero(fast)):
        problems.append(f"qd[{names[j]}] = {trace['qd'][i, j]:.4f} beyond ±{trace['qd_max'][j]:.4f} "
                        f"at t = {trace['t'][i]:.3f} s")
    return problems
