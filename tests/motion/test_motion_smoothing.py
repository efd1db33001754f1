"""JointSmoother (Ruckig): limits step by step, reaching, braking, retargeting, position limits."""

from __future__ import annotations

import numpy as np
import pytest

from harvest_bt.motion.config import ArmLimits, load_arm_config
from harvest_bt.motion.kinematics import ArmKinematics
from harvest_bt.motion.smoothing import JointSmoother

DT = 1.0 / 120.0


@pytest.fixture(scope="module")
def limits():
    config = load_arm_config()
    return ArmLimits.from_config(config, ArmKinematics.from_urdf(config.urdf, config.arm_joints))


def run(smoother: JointSmoother, steps: int) -> np.ndarray:
    return np.array([smoother.step()[0] for _ in range(steps)])


def assert_within_limits(q: np.ndarray, limits: ArmLimits, dt: float = DT) -> None:
    """Finite differences of the setpoints stay within the velocity, acceleration and jerk limits."""
    v = np.diff(q, axis=0) / dt
    a = np.diff(v, axis=0) / dt
    j = np.diff(a, axis=0) / dt
    tol = 1 + 1e-6
    assert np.all(np.abs(v) <= limits.max_velocity * tol + 1e-9), np.abs(v).max(axis=0)
    assert np.all(np.abs(a) <= limits.max_acceleration * tol + 1e-6), np.abs(a).max(axis=0)
    assert np.all(np.abs(j) <= limits.max_jerk * tol + 1e-3), np.abs(j).max(axis=0)
    assert np.all(q >= limits.lower) and np.all(q <= limits.upper)


def test_reaches_target_within_limits(limits):
    smoother = JointSmoother(limits, DT)
    q0 = np.zeros(6)
    target = np.array([1.0, -0.5, 0.8, -2.0, 1.5, 2.5])
    smoother.reset(q0)
    smoother.set_target(target)
    assert not smoother.reached
    q = [q0]
    while not smoother.reached:
        q.append(smoother.step()[0])
        assert len(q) < 10 * 120, "did not reach the target in 10 s"
    q = np.array(q)
    assert_within_limits(q, limits)
    np.testing.assert_allclose(q[-1], target, atol=1e-9)
    assert smoother.at_rest
    # the reported velocity and acceleration are within the limits too
    _, qd, qdd = smoother.step()
    np.testing.assert_allclose(qd, 0.0, atol=1e-9)


def test_brake_comes_to_rest_within_limits(limits):
    smoother = JointSmoother(limits, DT)
    smoother.reset(np.zeros(6))
    smoother.set_target(np.full(6, 2.0))
    moving = run(smoother, 30)
    assert not smoother.at_rest and np.abs(smoother.velocity).max() > 0.5
    smoother.brake()
    braking = [run(smoother, 1)[0]]
    while not smoother.reached:
        braking.append(smoother.step()[0])
        assert len(braking) < 120
    q = np.vstack([moving, braking])
    assert_within_limits(q, limits)
    assert smoother.at_rest
    np.testing.assert_allclose(run(smoother, 5), np.repeat(q[-1:], 5, axis=0), atol=1e-12)


def test_retarget_mid_motion_is_continuous(limits):
    smoother = JointSmoother(limits, DT)
    smoother.reset(np.zeros(6))
    smoother.set_target(np.full(6, 1.0))
    first = run(smoother, 25)
    v_before = smoother.velocity.copy()
    smoother.set_target(np.full(6, -1.0))  # reverse while moving fast
    second = run(smoother, 300)
    q = np.vstack([first, second])
    assert_within_limits(q, limits)  # no velocity jump: the acceleration bound holds across the switch
    v_after = (second[0] - first[-1]) / DT
    assert np.all(np.abs(v_after - v_before) <= limits.max_acceleration * DT * 1.5)
    np.testing.assert_allclose(q[-1], -1.0, atol=1e-9)


def test_stream_with_target_velocity_arrives_each_period(limits):
    """Targets every 10 steps with a velocity and a minimum duration of one period: a steady stream
    reaches each target at the period's end and flows without stopping."""
    smoother = JointSmoother(limits, DT)
    smoother.reset(np.zeros(6))
    step = np.array([0.02, -0.01, 0.015, 0.0, 0.01, -0.02])
    q_all = [np.zeros(6)]
    for i in range(1, 41):
        smoother.set_target(i * step, step * 12.0, min_duration=10 * DT)
        q_all.extend(run(smoother, 10))
        if i > 10:  # after the start-up transient
            np.testing.assert_allclose(q_all[-1], i * step, atol=1e-9)
            np.testing.assert_allclose(smoother.velocity, step * 12.0, atol=1e-9)
    assert_within_limits(np.array(q_all), limits)


def test_positions_never_leave_the_limits(limits):
    smoother = JointSmoother(limits, DT)
    start = limits.upper - 0.3
    smoother.reset(start)
    # A target beyond the limit is clamped; a target velocity pushing into the limit is reduced.
    smoother.set_target(limits.upper + 1.0, limits.max_velocity, min_duration=10 * DT)
    q = run(smoother, 240)
    assert_within_limits(np.vstack([start, q]), limits)
    np.testing.assert_allclose(q[-1], limits.upper, atol=1e-6)
    # Reversing a fast joint right beside a limit is caught by the output clip.
    smoother.reset(limits.upper - 0.05, 0.9 * limits.max_velocity)
    q = run(smoother, 240)
    assert np.all(q <= limits.upper) and np.all(q >= limits.lower)


def test_random_retargets_never_fail_or_exceed_limits(limits):
    """Extreme targets (beyond the limits, at and over the velocity/acceleration bounds), retargeted
    every few steps, braking now and then: Ruckig never errors and the setpoints stay within limits."""
    rng = np.random.default_rng(0)
    smoother = JointSmoother(limits, DT)
    smoother.reset(np.zeros(6))
    q = [np.zeros(6)]
    for _ in range(400):
        r = rng.random()
        if r < 0.1:
            smoother.brake()
        else:
            smoother.set_target(rng.uniform(limits.lower - 0.5, limits.upper + 0.5),
                                rng.uniform(-2, 2, 6) * limits.max_velocity if r < 0.8 else None,
                                rng.uniform(-2, 2, 6) * limits.max_acceleration if r < 0.5 else None,
                                min_duration=1 / 12 if r < 0.6 else None)
        q.extend(run(smoother, int(rng.integers(1, 15))))
    assert_within_limits(np.array(q), limits)


def test_a_paced_target_reached_up_to_round_off_is_finished(limits):
    """The state met in a sim retract: at the target up to 1e-14 rad, "moving" at 8e-14 rad/s with
    1.9e-11 rad/s², the target paced with a minimum duration of one control period. step() flushes
    the round-off; that must finish the move, not make Ruckig plan a fresh paced trajectory at every
    step (a livelock that never reports the target reached)."""
    q = np.array([0.1741, -0.0209, 2.1027, 0.3624, -0.5396, -0.3018])
    smoother = JointSmoother(limits, DT)
    smoother.reset(q)
    smoother._input.current_velocity = np.array([0, 0, 7.93e-14, 0, 0, 0])
    smoother._input.current_acceleration = np.array([0, 0, 1.9e-11, 0, 0, 0])
    smoother.set_target(q + np.array([-2.3e-14, -2.3e-14, 4.1e-14, 2.3e-14, 0, 0]), np.zeros(6), np.zeros(6),
                        min_duration=10 * DT)
    steps = 0
    while not smoother.reached and steps < 100:
        smoother.step()
        steps += 1
    assert smoother.reached and smoother.failed is None and steps <= 12
    assert np.allclose(smoother.position, q, atol=1e-9)
