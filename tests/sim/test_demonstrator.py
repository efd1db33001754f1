"""The scripted demonstrator: pre-grasp, in along the approach axis, close — checked on its own chunks."""

from __future__ import annotations

import numpy as np

from harvest_bt.drivers.demonstrator import ScriptedDemonstrator
from harvest_bt.method.approach import approach_axis, grasp_orientation
from harvest_bt.method.state import ee_state, harvest_point_state
from harvest_bt.method.transforms import rotvec_to_matrix

HOME = np.array([0.30, 0.0, 0.50])
R_HOME = grasp_orientation(np.array([1.0, 0.0, 0.0]))


def rollout(policy, P, p=HOME, R=R_HOME, queries=12, k=50):
    """Integrate k actions of each chunk, re-querying like the tree does; returns positions and openings."""
    p, R = p.copy(), R.copy()
    ps, gs = [p.copy()], []
    for _ in range(queries):
        chunk = policy.predict(None, ee_state(p, R, 1.0), harvest_point_state(P, p, True, 0.9))
        for a in chunk[:k]:
            p = p + a[:3]
            R = rotvec_to_matrix(a[3:6]) @ R
            ps.append(p.copy())
            gs.append(a[6])
    return np.array(ps), np.array(gs), R


def test_it_passes_the_pregrasp_comes_in_on_the_axis_and_closes_at_the_fruit_body():
    P = np.array([0.70, 0.15, 0.55])
    policy = ScriptedDemonstrator()
    ps, gs, R = rollout(policy, P)
    axis = approach_axis(P)
    goal = P + policy.grasp_depth * axis
    first_close = int(np.argmax(gs < 0.5))
    assert gs[first_close] == 0.0 and np.all(gs[first_close:] == 0.0)
    assert np.linalg.norm(ps[first_close] - goal) <= policy.close_tolerance + policy.step
    assert np.allclose(R[:, 2], axis, atol=1e-3)
    # the last 8 cm before the goal are on the approach line (lateral error under 2 cm)
    rel = ps[: first_close + 1] - P
    along = rel @ axis
    lateral = np.linalg.norm(rel - np.outer(along, axis), axis=1)
    near = along > -0.08
    assert near.any() and lateral[near].max() <= 0.02
    # speed bound per action
    assert np.linalg.norm(np.diff(ps, axis=0), axis=1).max() <= policy.step + 1e-12


def test_noise_is_seeded():
    P = np.array([0.7, 0.0, 0.5])
    a = ScriptedDemonstrator(noise=0.002, seed=3).predict(None, ee_state(HOME, R_HOME, 1), harvest_point_state(P, HOME, True, 1))
    b = ScriptedDemonstrator(noise=0.002, seed=3).predict(None, ee_state(HOME, R_HOME, 1), harvest_point_state(P, HOME, True, 1))
    c = ScriptedDemonstrator(noise=0.002, seed=4).predict(None, ee_state(HOME, R_HOME, 1), harvest_point_state(P, HOME, True, 1))
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_within_the_turn_zone_the_hand_keeps_its_orientation():
    P = np.array([0.70, 0.15, 0.55])
    axis = approach_axis(P)
    R_off = rotvec_to_matrix(np.array([0.0, 0.0, np.radians(15.0)])) @ grasp_orientation(axis)  # 15° of yaw
    near = P - 0.01 * axis  # 1 cm before the harvest point: 4.5 cm from the grasp point, on the line
    e_t = harvest_point_state(P, near, True, 0.9)
    turning = ScriptedDemonstrator().predict(None, ee_state(near, R_off, 1.0), e_t)
    assert np.linalg.norm(turning[0, 3:6]) > 0.01  # without a zone it turns there
    held = ScriptedDemonstrator(turn_zone=0.08).predict(None, ee_state(near, R_off, 1.0), e_t)
    assert np.all(held[:, 3:6] == 0.0)
    assert np.allclose(held[:, :3], turning[:, :3])  # the same way in, and the same close
    far = P - 0.25 * axis
    chunk = ScriptedDemonstrator(turn_zone=0.08, rot_speed=0.2).predict(None, ee_state(far, R_off, 1.0),
                                                                         harvest_point_state(P, far, True, 0.9))
    turned = np.linalg.norm(chunk[:, 3:6], axis=1)
    assert np.isclose(turned[0], 0.2 / 12.0)  # 0.2 rad/s at 12 Hz while far
    assert np.isclose(turned.sum(), np.radians(15.0), atol=1e-6)  # and all of the 15° before the zone


def rollout_with_gripper(policy, P, p, g, queries=10, k=50, rate=2.0 / 12.0):
    """Like :func:`rollout`, with a gripper that follows its command at ``rate`` per action; returns
    positions, the commands and the openings after each action."""
    p, R = p.copy(), R_HOME.copy()
    ps, cmds, gs = [p.copy()], [], [g]
    for _ in range(queries):
        chunk = policy.predict(None, ee_state(p, R, g), harvest_point_state(P, p, True, 0.9))
        for a in chunk[:k]:
            p = p + a[:3]
            R = rotvec_to_matrix(a[3:6]) @ R
            g = g + float(np.clip(a[6] - g, -rate, rate))
            ps.append(p.copy())
            cmds.append(a[6])
            gs.append(g)
    return np.array(ps), np.array(cmds), np.array(gs)


def test_parting_comes_in_nearly_closed_opens_before_the_fruit_then_closes_on_it():
    P = np.array([0.70, 0.15, 0.55])
    axis = approach_axis(P)
    policy = ScriptedDemonstrator(part_at=0.04, grip_rate=2.0)
    ps, cmds, gs = rollout_with_gripper(policy, P, HOME, 1.0)
    along = (ps - P) @ axis
    close = int(np.argmax(cmds == 0.0))
    assert cmds[close] == 0.0 and np.all(cmds[close:] == 0.0)  # it closes once, at the end
    goal = P + policy.grasp_depth * axis
    assert np.linalg.norm(ps[close] - goal) <= policy.close_tolerance + policy.step
    before = np.arange(close)
    # on the line and short of the part point the fingers are commanded nearly closed ...
    short = before[(along[before] > -policy.standoff + 0.01) & (along[before] < -0.04 - 1e-9)]
    assert short.size and np.all(cmds[short] == policy.part_opening)
    # ... the hand waits at the part point (the step that reaches it may end one step past) until
    # they are open, and goes further only open
    past = before[along[before] > -0.04 + policy.step + 1e-9]
    assert past.size and np.all(gs[past] >= 0.95) and np.all(cmds[past] == 1.0)
    opening = before[(cmds[before] == 1.0) & (gs[before] < 0.95)]
    assert opening.size >= 4  # 0.85 of travel at 2/s and 12 Hz: 5 periods standing still
    assert np.allclose(ps[opening + 1], ps[opening])
    assert np.isclose(along[opening[0]], -0.04, atol=policy.step)


def test_parting_from_a_handover_closes_the_fingers_first_or_goes_on_open_past_the_part_point():
    P = np.array([0.70, 0.15, 0.55])
    axis = approach_axis(P)
    policy = ScriptedDemonstrator(part_at=0.04)
    on_line = P - 0.07 * axis  # on the line, 3 cm short of the part point, fingers open (a learner's state)
    chunk = policy.predict(None, ee_state(on_line, grasp_orientation(axis), 1.0), harvest_point_state(P, on_line, True, 0.9))
    assert np.all(chunk[:4, :3] == 0.0) and np.all(chunk[:4, 6] == policy.part_opening)  # stands while they close
    assert np.linalg.norm(chunk[:, :3].sum(axis=0)) > 0.02  # then comes in
    past = P - 0.02 * axis  # already past the part point, fingers open: straight in, open
    chunk = policy.predict(None, ee_state(past, grasp_orientation(axis), 1.0), harvest_point_state(P, past, True, 0.9))
    assert np.linalg.norm(chunk[0, :3]) > 0 and chunk[0, 6] == 1.0
    # without part_at the fingers stay open until the close, whatever the opening
    plain = ScriptedDemonstrator().predict(None, ee_state(on_line, grasp_orientation(axis), 0.1),
                                           harvest_point_state(P, on_line, True, 0.9))
    assert set(np.unique(plain[:, 6])) <= {0.0, 1.0} and plain[0, 6] == 1.0
