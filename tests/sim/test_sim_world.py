"""The MuJoCo world of the simulated canopy: model assembly, arm, gripper, magnets, leaves, bin."""

from __future__ import annotations

import math

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from harvest_bt.drivers.sim.groundtruth import annotated_harvest_point  # noqa: E402
from harvest_bt.drivers.sim.home import HOME_TCP_POSITION, home_q  # noqa: E402
from harvest_bt.drivers.sim.presets import PRESETS, preset  # noqa: E402
from harvest_bt.drivers.sim.world import SimWorld  # noqa: E402
from harvest_bt.method.approach import approach_axis, grasp_orientation  # noqa: E402
from harvest_bt.motion.closed_form import arm_fk, arm_geometry, arm_ik  # noqa: E402

HOME_Q = home_q()


@pytest.fixture(scope="module")
def world():
    return SimWorld(preset("sparse"))


@pytest.fixture
def w(world):
    world.reset()
    world.data.xfrc_applied[:] = 0.0
    yield world
    world.data.xfrc_applied[:] = 0.0
    world.reset()


def test_model_compiles_with_arm_tree_fruits_and_camera(w):
    m = w.model
    layout = w.layout
    assert w.arm_joint_names == [f"joint{i}" for i in range(1, 7)]
    assert m.nu == 13  # 6 position + 6 velocity servos + the gripper
    assert m.camera("wrist").id == w.camera_id
    assert sorted(w.fruit_ids) == [f.id for f in layout.fruits]
    for i in w.fruit_ids:  # free joints only on top-level bodies
        assert m.body_parentid[w.fruit_body_id(i)] == 0
    welds = [e for e in range(m.neq) if m.eq_type[e] == mujoco.mjtEq.mjEQ_WELD]
    assert len(welds) == len(layout.fruits)
    assert m.opt.timestep == pytest.approx(0.002)
    assert w.leaf_geom_mask.sum() == len(layout.leaves)
    assert w.branch_geom_mask.sum() == len(layout.branches) + 1  # + the trunk
    assert w.finger_geom_mask.sum() == 2
    assert w.data.ncon == 0, "nothing touches anything at reset"
    assert np.allclose(w.arm_q(), HOME_Q)
    assert w.gripper_opening() == pytest.approx(1.0)


def test_home_q_puts_the_tcp_at_the_home_pose(w):
    w.set_arm_q(HOME_Q)
    T = w.tcp_pose()
    assert np.allclose(T[:3, 3], HOME_TCP_POSITION, atol=1e-4)
    assert np.allclose(T[:3, 2], [1.0, 0.0, 0.0], atol=1e-6)  # approach axis along +x_B
    assert abs(T[2, 1]) < 1e-6  # fingers open along y_E: horizontal
    assert np.all(HOME_Q >= w.arm_lower) and np.all(HOME_Q <= w.arm_upper)


def test_closed_form_kinematics_match_mujoco(w):
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = rng.uniform(w.arm_lower * 0.8, w.arm_upper * 0.8)
        w.set_arm_q(q)
        assert np.allclose(arm_fk(q), w.tcp_pose(), atol=1e-6)
        T = w.tcp_pose()
        q_ik = arm_ik(T[:3, 3], T[:3, :3], q_ref=q)
        if q_ik is not None:
            assert np.allclose(arm_fk(q_ik), T, atol=1e-6)


def test_camera_pose_is_the_urdf_optical_frame(w):
    # URDF camera_joint: xyz (-0.05, 0, -0.10), rpy (0, 0, -pi/2) in the tcp frame.
    T_EC = np.eye(4)
    T_EC[:3, :3] = [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    T_EC[:3, 3] = [-0.05, 0.0, -0.10]
    assert np.allclose(arm_geometry().T_EC, T_EC, atol=1e-6)
    for q in (HOME_Q, HOME_Q + np.array([0.3, -0.2, 0.1, 0.4, -0.3, 0.5])):
        w.set_arm_q(q)
        T_BE, T_BC = w.tcp_pose(), w.camera_pose()
        assert np.allclose(T_BC, T_BE @ T_EC, atol=1e-6)
        assert np.allclose(T_BC[:3, 2], T_BE[:3, 2], atol=1e-6)  # optical axis = approach axis
        # The MuJoCo camera looks along -z with +y up: the optical frame rotated 180° about x.
        R_cam = w.data.cam_xmat[w.camera_id].reshape(3, 3)
        assert np.allclose(R_cam, T_BC[:3, :3] @ np.diag([1.0, -1.0, -1.0]), atol=1e-6)
        assert np.allclose(w.data.cam_xpos[w.camera_id], T_BC[:3, 3], atol=1e-9)


def test_fruits_hang_still_when_nothing_touches_them(w):
    start = {i: w.fruit_centre(i) for i in w.fruit_ids}
    rest = np.array([leaf.rest_angle for leaf in w.layout.leaves])
    w.step(1000)  # 2 s
    assert w.time == pytest.approx(2.0)
    for i in w.fruit_ids:
        s = w.fruit_state(i)
        assert s.attached and s.detached_at is None
        assert np.linalg.norm(s.centre - start[i]) < 1e-3
        assert not (s.touching_arm or s.touching_fingers or s.in_bin or s.on_ground)
    assert np.allclose(w.leaf_angles(), rest, atol=1e-3)
    assert np.allclose(w.leaf_swing_angles(), 0.0, atol=1e-3)
    assert np.allclose(w.arm_q(), HOME_Q, atol=1e-4)
    # The magnet check reads the first data.ne efc rows as the equality rows, in equality-id order.
    d = w.data
    assert np.all(d.efc_type[: d.ne] == mujoco.mjtConstraint.mjCNSTR_EQUALITY)
    assert np.all(np.diff(d.efc_id[: d.ne]) >= 0)
    assert d.ne == 1 + 6 * len(w.fruit_ids)  # the finger mimic + one weld per fruit
    for i in w.fruit_ids:
        assert w.magnet_force(i) == pytest.approx(0.15 * 9.81, rel=1e-3)


@pytest.mark.parametrize("fraction, holds", [(0.8, True), (1.25, False)])
def test_magnet_holds_below_its_pull_force_and_breaks_above(w, fraction, holds):
    fruit = w.layout.fruits[0]
    b = w.fruit_body_id(fruit.id)
    pull = -approach_axis(fruit.centre)  # towards the robot, horizontally
    w.data.xfrc_applied[b, :3] = fraction * fruit.pull_force * pull
    w.step(250)  # 0.5 s
    s = w.fruit_state(fruit.id)
    assert s.attached is holds
    if holds:
        assert s.detached_at is None
        # weld force = |applied + gravity| (the applied force is horizontal)
        expected = math.hypot(fraction * fruit.pull_force, 0.15 * 9.81)
        assert w.magnet_force(fruit.id) == pytest.approx(expected, rel=0.02)
        assert np.linalg.norm(s.centre - np.asarray(fruit.centre)) < 5e-3  # the weld gives a little
    else:
        assert s.detached_at is not None and 0.0 < s.detached_at < 0.1
        assert w.fruit_state(fruit.id).centre[2] < fruit.centre[2] - 0.05  # it fell
    others = [i for i in w.fruit_ids if i != fruit.id]
    assert all(w.is_attached(i) for i in others)


def test_leaf_is_pushed_aside_then_swings_back_to_rest(w):
    k = 0
    leaf = w.layout.leaves[k]
    b = w.leaf_body_id(k)
    R = leaf.rest_rotation()  # columns: blade length, width (flap axis), normal
    w.data.xfrc_applied[b, :3] = 0.3 * R[:, 2]  # 0.3 N on the blade's face: it flaps
    w.step(100)
    assert abs(w.leaf_angles()[k] - leaf.rest_angle) > 0.2
    w.data.xfrc_applied[b, :3] = 0.3 * R[:, 1]  # then sideways, in its plane: it swings
    w.step(100)
    assert abs(w.leaf_swing_angles()[k]) > 0.2
    w.data.xfrc_applied[b, :3] = 0.0
    w.step(500)
    assert abs(w.leaf_angles()[k] - leaf.rest_angle) < 0.02
    assert abs(w.leaf_swing_angles()[k]) < 0.02
    assert np.allclose(w.leaf_angles(), [lf.rest_angle for lf in w.layout.leaves], atol=0.02)


def test_gripper_closes_and_opens_as_one_dof(w):
    m = w.model
    right = m.jnt_qposadr[m.joint("finger_right_joint").id]
    left = m.jnt_qposadr[m.joint("finger_left_joint").id]
    w.set_gripper_opening(0.0)
    w.step(500)
    assert w.gripper_opening() < 0.02
    assert w.data.qpos[right] == pytest.approx(w.data.qpos[left], abs=1e-3)
    w.set_gripper_opening(0.5)
    w.step(500)
    assert w.gripper_opening() == pytest.approx(0.5, abs=0.02)
    assert w.data.qpos[right] == pytest.approx(0.5 * w.gripper_max_opening, abs=1e-3)
    w.set_gripper_opening(1.0)
    w.step(500)
    assert w.gripper_opening() > 0.98


def test_arm_tracks_a_joint_target(w):
    target = HOME_Q + np.array([0.25, -0.15, -0.1, 0.4, 0.3, -0.4])
    w.set_arm_targets(target)
    w.step(500)  # 1 s
    assert np.max(np.abs(w.arm_q() - target)) < 2e-3
    assert np.max(np.abs(w.arm_qd())) < 0.05


def test_streamed_targets_with_velocity_feed_forward_track_closely(w):
    amp, freq, period = 0.3, 0.4, 1 / 125
    err = 0.0
    for k in range(250):  # 2 s of a sine on every joint
        t = (k + 1) * period
        q = HOME_Q - 0.15 * np.array([0, 0, 1, 0, 0, 0]) + amp * np.sin(2 * np.pi * freq * t) * np.array([1, 0.5, 0.5, 1, 1, 1])
        qd = amp * 2 * np.pi * freq * np.cos(2 * np.pi * freq * t) * np.array([1, 0.5, 0.5, 1, 1, 1])
        w.set_arm_targets(q, qd, duration=period)
        w.step(4)
        if t > 0.5:
            err = max(err, float(np.max(np.abs(w.arm_q() - q))))
    assert err < 3e-3


def test_fruit_dropped_above_the_bin_ends_in_the_bin(w):
    w.place_fruit(1, [0.03, -0.42, 0.55])
    assert not w.is_attached(1)
    w.step(750)
    s = w.fruit_state(1)
    assert s.in_bin and not s.on_ground
    assert w.fruits_in_bin() == [1]
    w.place_fruit(2, [0.45, 0.35, 0.25])
    w.step(500)
    s = w.fruit_state(2)
    assert s.on_ground and not s.in_bin


def _move(world, q, p0, p1, R, speed=0.1, rate=125.0):
    n = int(np.linalg.norm(p1 - p0) / speed * rate) + 1
    for k in range(1, n + 1):
        q_new = arm_ik(p0 + (p1 - p0) * k / n, R, q_ref=q)
        assert q_new is not None
        world.set_arm_targets(q_new, (q_new - q) * rate, duration=1 / rate)
        world.step(int(round(1 / rate / world.model.opt.timestep)))
        q = q_new
    return q


def _close_on(world, fruit):
    """Put the open hand 15 cm before the fruit's harvest point on its approach axis, move in to the
    centre and close; returns the joints, the centre, the approach axis and the grasp orientation."""
    c = np.asarray(fruit.centre)
    u = approach_axis(c)
    R = grasp_orientation(u)
    hp = annotated_harvest_point(c, fruit.radius, fruit.stem_anchor)
    q = arm_ik(hp - 0.15 * u, R, q_ref=HOME_Q)
    world.set_arm_q(q)
    q = _move(world, q, hp - 0.15 * u, c, R)
    attached = world.is_attached(fruit.id)
    world.set_gripper_opening(0.0)
    world.step(300)
    return q, c, u, R, attached


def test_grasp_pull_off_and_release_into_the_bin(w):
    fruit = w.layout.fruits[0]
    q, c, u, R, attached = _close_on(w, fruit)
    assert attached
    s = w.fruit_state(fruit.id)
    assert s.touching_fingers and not s.touching_arm and s.attached
    assert w.fruit_in_gripper() == fruit.id
    assert w.tcp_fruit_distance(fruit.id) < 0.0  # the tcp is inside the fruit: approach success
    assert 0.6 < w.gripper_opening() < 0.95  # stopped by the fruit (r ≈ 37 mm of the 45 mm travel)
    q = _move(w, q, c, c - 0.15 * u + np.array([0.0, 0.0, 0.03]), R)
    s = w.fruit_state(fruit.id)
    assert not s.attached and s.detached_at is not None
    assert s.touching_fingers
    assert np.linalg.norm(s.centre - w.tcp_pose()[:3, 3]) < 0.01  # still in the gripper
    q_bin = arm_ik(np.array([0.0, -0.45, 0.55]), grasp_orientation(np.array([0.0, -1.0, 0.0])), q_ref=q)
    for k in range(1, 201):
        w.set_arm_targets(q + (q_bin - q) * k / 200)
        w.step(4)
    assert w.fruit_state(fruit.id).touching_fingers
    w.set_gripper_opening(1.0)
    w.step(750)
    assert w.fruit_in_gripper() is None
    assert w.fruits_in_bin() == [fruit.id]
    assert sorted(w.fruits_attached()) == [i for i in w.fruit_ids if i != fruit.id]


def test_pushing_into_a_fruit_knocks_it_off(w):
    fruit = w.layout.fruits[0]
    c = np.asarray(fruit.centre)
    u = approach_axis(c)
    R = grasp_orientation(u)
    start = c - 0.15 * u
    q = arm_ik(start, R, q_ref=HOME_Q)
    w.set_arm_q(q)
    w.set_gripper_opening(0.0, instant=True)
    w.step(300)
    from harvest_bt.drivers.sim.devices import SimReferee

    referee = SimReferee(w, _StubGripper())
    referee.begin_attempt(fruit.id)
    touched = False
    n = 150
    for k in range(1, n + 1):  # drive the closed fingers 7 cm past the centre at 0.1 m/s
        q_new = arm_ik(start + (0.22 * k / n) * u, R, q_ref=q)
        w.set_arm_targets(q_new, (q_new - q) * 125, duration=1 / 125)
        q = q_new
        w.step(4)
        referee.observe()
        s = w.fruit_state(fruit.id)
        touched |= s.touching_fingers or s.touching_arm or not s.attached
    s = w.fruit_state(fruit.id)
    assert touched
    assert not s.attached and s.detached_at is not None
    verdict = referee.judge("failure", None)
    assert verdict["reason"] == "knocked off"
    hand = verdict["knock_off"]  # closed fingers on the line through the centre, tool on the approach axis
    assert hand["gripper_opening"] < 0.1 and hand["tool_axis_deg"] < 3.0 and hand["orientation_error_deg"] < 3.0
    assert abs(hand["tcp_offset_m"][1]) < 0.005 and 0.0 < hand["t_s"] <= n / 125 + 1e-6


def test_a_480_hz_physics_step_is_stable_too():
    world = SimWorld(preset("clustered"), timestep=1 / 480)
    start = {i: world.fruit_centre(i) for i in world.fruit_ids}
    world.step(960)
    assert all(world.is_attached(i) for i in world.fruit_ids)
    assert max(np.linalg.norm(world.fruit_centre(i) - start[i]) for i in world.fruit_ids) < 1e-3


@pytest.mark.slow
def test_a_naive_straight_approach_harvests_most_preset_fruits():
    """Each of the 25 preset fruits from a fresh reset: straight in from 15 cm, close, pull back.
    Leaf-occluded fruits are sometimes knocked off by a leaf pressed onto them (the paper's failure
    mode (b)); the free ones always come off in the gripper."""

    results = []
    for name in PRESETS:
        world = SimWorld(preset(name))
        for f in world.layout.fruits:
            world.reset()
            q, c, u, R, _ = _close_on(world, f)
            _move(world, q, c, c - 0.15 * u + np.array([0.0, 0.0, 0.03]), R)
            s = world.fruit_state(f.id)
            results.append((name, f.id, s.touching_fingers and not s.attached))
    assert sum(ok for *_, ok in results) >= 20, results
    assert all(ok for name, _, ok in results if name == "sparse")


class _StubWorld:
    """The ground truth SimReferee reads, set by hand."""

    def __init__(self):
        self.attached, self.binned, self.target_g, self.opening = {1, 2}, set(), 1.0, 0.08

    def fruits_attached(self):
        return sorted(self.attached)

    def fruits_in_bin(self):
        return sorted(self.binned)

    def gripper_target(self):
        return self.target_g

    def gripper_opening(self):
        return self.opening

    def tcp_fruit_distance(self, fruit_id):
        return 0.0

    time = 0.0
    tcp = np.eye(4)

    def fruit_centre(self, fruit_id):
        return np.array([0.6, 0.0, 0.5])

    def fruit_radius(self, fruit_id):
        return 0.04

    def fruit_stem_anchor(self, fruit_id):
        return np.array([0.6, 0.0, 0.6])  # straight above: P is 15° below the equator, towards the base

    def fruit_body_axes(self, fruit_id):
        return np.full(3, 0.04), np.eye(3)  # a sphere

    def tcp_pose(self):
        return self.tcp


class _StubGripper:
    held = None

    def held_fruit(self):
        return self.held


def test_referee_names_a_fruit_held_and_lost_on_the_way_dropped_not_empty():
    from harvest_bt.drivers.sim.devices import SimReferee

    world, gripper = _StubWorld(), _StubGripper()
    referee = SimReferee(world, gripper)
    referee.begin_attempt(1)
    world.target_g, world.opening = 0.0, 0.06
    gripper.held = 1                 # closed on the fruit, which leaves its magnet between the fingers
    world.attached = {2}
    referee.observe()
    gripper.held = None              # it slips out on the way to the bin; the fingers shut on nothing
    world.opening = 0.01
    referee.observe()
    verdict = referee.judge("success", None)
    assert verdict["success"] is False and verdict["approach"] is True
    assert verdict["reason"] == "dropped" and verdict["knocked_off"] == []
    world.binned = {1}               # the same attempt with the fruit in the bin is a success
    assert referee.judge("success", None)["success"] is True


def test_referee_says_where_the_hand_was_when_the_target_was_knocked_off():
    from harvest_bt.drivers.sim.devices import SimReferee
    from harvest_bt.method.transforms import rotvec_to_matrix

    world, gripper = _StubWorld(), _StubGripper()
    referee = SimReferee(world, gripper)
    referee.begin_attempt(1)
    # the fruit at (0.6, 0, 0.5), r = 4 cm, stem straight up: P = centre + r(−cos 15°, 0, −sin 15°);
    # the approach frame there is x (along), y (sideways), z (up)
    P = np.array([0.6 - 0.04 * math.cos(math.radians(15)), 0.0, 0.5 - 0.04 * math.sin(math.radians(15))])
    world.tcp = np.eye(4)
    world.tcp[:3, :3] = rotvec_to_matrix(np.array([0.0, 0.0, math.radians(10)])) @ grasp_orientation(np.eye(3)[0])
    world.tcp[:3, 3] = P + np.array([0.01, 0.015, -0.002])  # 1 cm in, 1.5 cm to the side, turned 10° about up
    world.time = 2.5
    referee.observe()                # still on its magnet: the hand is noted
    world.attached, world.time = {2}, 2.5 + 1 / 12
    world.tcp[:3, 3] += 0.01         # the hand goes on; the fruit has left its magnet, not held
    referee.observe()
    verdict = referee.judge("failure", "budget exceeded")
    assert verdict["reason"] == "knocked off" and verdict["knocked_off"] == [1]
    hand = verdict["knock_off"]      # where the hand was the last period the fruit still hung
    assert hand["tcp_offset_m"] == pytest.approx([0.01, 0.015, -0.002], abs=1e-4)
    assert hand["orientation_error_deg"] == pytest.approx(10.0, abs=0.01)
    assert hand["tool_axis_deg"] == pytest.approx(10.0, abs=0.01)  # a turn about up tilts the tool axis
    assert hand["gripper_opening"] == pytest.approx(0.08) and hand["t_s"] == pytest.approx(2.5)
    referee.begin_attempt(2)         # a new attempt starts clean
    assert referee.judge("failure", None)["knock_off"] is None
