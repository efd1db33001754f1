"""Motion-layer cost per ACT action: warm-started IK (Pinocchio) + one control period of Ruckig setpoints.

The stream is a realistic one: 600 actions of 5–10 mm (plus a small turn) that shuttle the TCP between
its start and a point 40 cm ahead, executed by :class:`CartesianExecutor` on a perfect-tracking fake
arm whose command call only stores the setpoint (so the arm costs nothing). One control period is 10
servo steps (120 Hz servo, 12 Hz control). Reported, as medians over the actions:

- IK per action (and its iterations), from the executor's ``ik_time_s`` accounting;
- Ruckig per action: the same joint targets replayed through a fresh :class:`JointSmoother`
  (``set_target`` + 10 ``step`` calls), which isolates Ruckig from everything else;
- IK + Ruckig per action (the goal: ≤ 0.2 ms), and the whole ``execute_action`` for comparison;
- per servo step: the step that recalculates the trajectory (the first after a new target) and the
  steps that only sample it;
- a 20 cm retract: the up-front planning of ``start_move`` and the cost of each ``step()``.

Run: /root/hbt-cache/venv-dev/bin/python benchmarks/bench_motion.py
"""

from __future__ import annotations

import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from harvest_bt.motion.config import ArmLimits, load_arm_config  # noqa: E402
from harvest_bt.motion.executor import CartesianExecutor  # noqa: E402
from harvest_bt.motion.kinematics import ArmKinematics  # noqa: E402
from harvest_bt.motion.smoothing import JointSmoother  # noqa: E402

# TCP at (0.30, 0.10, 0.65), approach axis forward and 29° down; 40 cm along it stays reachable and non-singular.
START_Q = np.array([0.56, -0.328, 1.462, -0.557, 1.08, -0.994])
N_ACTIONS = 600
SERVO_RATE, CONTROL_RATE = 120.0, 12.0


class CheapArm:
    """Perfect tracker whose command only stores the setpoint."""

    servo_rate = SERVO_RATE

    def __init__(self, joint_names: list[str], q0: np.ndarray) -> None:
        self.joint_names, self.q = joint_names, q0.copy()

    def joint_positions(self) -> np.ndarray:
        return self.q

    def joint_velocities(self) -> np.ndarray:
        return np.zeros_like(self.q)

    def command_joint_positions(self, q: np.ndarray) -> None:
        self.q = q

    def stop(self) -> None:
        pass


class CheapGripper:
    def set_opening(self, g: float) -> None:
        pass

    def opening(self) -> float:
        return 1.0

    def is_holding(self) -> bool:
        return False

    def stop(self) -> None:
        pass


def shuttle_actions(start: np.ndarray, ahead: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """600 actions of 5–10 mm towards ``ahead``, then back to ``start``, and so on; small random turns."""
    actions = np.zeros((N_ACTIONS, 7))
    p, goal, other = start.copy(), ahead, start
    for i in range(N_ACTIONS):
        delta = goal - p
        dist = float(np.linalg.norm(delta))
        step = rng.uniform(0.005, 0.010)
        if dist <= step:
            move, (goal, other) = delta, (other, goal)
        else:
            move = delta * (step / dist)
        p = p + move
        actions[i, :3] = move
        actions[i, 3:6] = rng.normal(0.0, 0.002, size=3)
        actions[i, 6] = 1.0
    return actions


def main() -> None:
    config = load_arm_config()
    kin = ArmKinematics.from_urdf(config.urdf, config.arm_joints)
    limits = ArmLimits.from_config(config, kin)
    arm = CheapArm(kin.joint_names, START_Q)
    workspace = (np.array([-1.0, -1.0, 0.0]), np.array([1.5, 1.0, 1.5]))
    executor = CartesianExecutor(kin, arm, CheapGripper(), limits, named_poses={}, workspace=workspace,
                                 control_rate=CONTROL_RATE)
    T0 = kin.fk(START_Q)
    ahead = T0[:3, 3] + 0.40 * T0[:3, 2] / np.linalg.norm(T0[:3, 2])  # 40 cm along the approach axis
    actions = shuttle_actions(T0[:3, 3], ahead, np.random.default_rng(0))

    # Record what the executor hands to the smoother, to replay it through Ruckig alone.
    targets: list[tuple[np.ndarray, np.ndarray, float]] = []
    smoother_set_target = executor._smoother.set_target

    def recording_set_target(q, qd=None, qdd=None, min_duration=None):
        targets.append((q.copy(), None if qd is None else qd.copy(), min_duration))
        smoother_set_target(q, qd, qdd, min_duration)

    executor._smoother.set_target = recording_set_target

    ik_us, ik_iters, action_us = [], [], []
    for a in actions:
        ik_before, iters_before = executor.ik_time_s, executor.ik_iterations
        t0 = time.perf_counter()
        status = executor.execute_action(a)
        action_us.append((time.perf_counter() - t0) * 1e6)
        if not status.done:
            raise SystemExit(f"action failed: {status.reason}")
        ik_us.append((executor.ik_time_s - ik_before) * 1e6)
        ik_iters.append(executor.ik_iterations - iters_before)

    # Replay the same targets through a fresh smoother: 10 servo steps per action, timed per step.
    smoother = JointSmoother(limits, 1.0 / SERVO_RATE)
    smoother.reset(START_Q)
    steps = executor.servo_steps
    ruckig_us, first_step_us, sample_step_us = [], [], []
    clock = time.perf_counter
    for q, qd, min_duration in targets:
        t0 = clock()
        smoother.set_target(q, qd, min_duration=min_duration)
        t1 = clock()
        smoother.step()
        t2 = clock()
        for _ in range(steps - 1):
            smoother.step()
        t3 = clock()
        ruckig_us.append((t3 - t0) * 1e6)
        first_step_us.append((t2 - t1) * 1e6)
        sample_step_us.append((t3 - t2) * 1e6 / (steps - 1))

    med = statistics.median
    both_us = [i + r for i, r in zip(ik_us, ruckig_us)]
    lag = np.linalg.norm(executor.ee_pose()[:3, 3] - executor.target_pose[:3, 3])
    print(f"{N_ACTIONS} actions of 5-10 mm shuttling over 40 cm; {steps} servo steps per action "
          f"({SERVO_RATE:.0f} Hz servo / {CONTROL_RATE:.0f} Hz control); medians")
    print(f"IK + Ruckig per action: {med(both_us) / 1e3:.3f} ms (IK {med(ik_us) / 1e3:.3f} ms, "
          f"{np.mean(ik_iters):.1f} iterations; Ruckig {steps} servo steps {med(ruckig_us) / 1e3:.3f} ms)  "
          f"[goal <= 0.2 ms: {'met' if med(both_us) <= 200 else 'NOT met'}]")
    print(f"execute_action total (incl. action composition, clamps, observers): {med(action_us) / 1e3:.3f} ms; "
          f"p90 IK + Ruckig {np.percentile(both_us, 90) / 1e3:.3f} ms")
    print(f"Ruckig per servo step: {med(first_step_us):.1f} us recalculating (new target), "
          f"{med(sample_step_us):.2f} us sampling")
    print(f"tracking lag at the end of the stream: {lag * 1e3:.2f} mm")

    # A 20 cm retract along the approach axis: start_move solves the whole line up front.
    executor.stop()
    goal = executor.ee_pose()
    goal[:3, 3] -= 0.20 * goal[:3, 2]
    t0 = time.perf_counter()
    status = executor.start_move(goal)
    plan_ms = (time.perf_counter() - t0) * 1e3
    step_us = []
    while status.state == "running":
        t0 = time.perf_counter()
        status = executor.step()
        step_us.append((time.perf_counter() - t0) * 1e6)
    print(f"20 cm retract: start_move (IK of all {len(step_us)} waypoints) {plan_ms:.2f} ms, "
          f"step() {med(step_us[:-1]) / 1e3:.3f} ms per period, last step (settling) {step_us[-1] / 1e3:.3f} ms; "
          f"{status.state}")


if __name__ == "__main__":
    main()
