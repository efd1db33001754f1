"""Teleoperated demonstrations: the joint and Cartesian mappings by hand, LeRobot's teleoperator types
and the replaying leader, and `collect --teleop` in the sim: a leader arm replaying the joints of a
scripted demonstration records the same episode into the same dataset, which trains."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import GROUND_TRUTH
from harvest_bt.cli import main
from harvest_bt.drivers.sim.home import home_q
from harvest_bt.learning.collection.collect import collect
from harvest_bt.learning.collection.replay_leader import ReplayLeader, ReplayLeaderConfig, leader_recording
from harvest_bt.learning.collection.schema import REPO_ID
from harvest_bt.learning.collection.teleop import (CartesianMapping, JointMapping, check_teleop, make_teleoperator,
                                                   teleop_config)
from harvest_bt.method.transforms import apply_action, pose_to_matrix
from harvest_bt.motion.config import load_arm
from tiny_lerobot import TINY

SHAPE = (48, 64)


@pytest.fixture(scope="module")
def kinematics():
    return load_arm().kinematics


def _reading(kinematics, q, gripper=100.0):
    return {**{f"{n}.pos": float(np.degrees(v)) for n, v in zip(kinematics.joint_names, q)}, "gripper.pos": gripper}


def test_the_joint_mapping_moves_the_tcp_to_the_leaders_pose(kinematics):
    q_ref = np.array(home_q())
    T_ref = kinematics.fk(q_ref)
    q = q_ref + np.array([0.01, -0.02, 0.015, 0.01, -0.01, 0.02])
    mapping = JointMapping(kinematics)
    action = mapping(_reading(kinematics, q, gripper=25.0), T_ref, 1.0)
    np.testing.assert_allclose(apply_action(T_ref, action), kinematics.fk(q), atol=1e-9)
    assert action[6] == pytest.approx(0.25)
    # a leader far from the follower gives a clamped step along the way (the action the executor runs)
    far = mapping(_reading(kinematics, q_ref + 0.5), T_ref, 1.0)
    target = kinematics.fk(np.clip(q_ref + 0.5, kinematics.lower, kinematics.upper))  # a leader past a limit: at it
    assert np.linalg.norm(far[:3]) == pytest.approx(0.02)
    np.testing.assert_allclose(far[:3] / 0.02, (target[:3, 3] - T_ref[:3, 3]) / np.linalg.norm(target[:3, 3] - T_ref[:3, 3]))
    assert np.linalg.norm(far[3:6]) <= 0.15 + 1e-12
    with pytest.raises(ValueError, match="must name every follower arm joint"):
        JointMapping(kinematics, joints={"joint1": "shoulder_pan.pos"})


def test_the_cartesian_mapping_steps_in_the_base_frame_and_holds_the_gripper():
    mapping = CartesianMapping(step=0.01)
    T = pose_to_matrix(np.array([0.3, 0.0, 0.5]), np.zeros(3))
    np.testing.assert_allclose(mapping({"delta_x": 1.0, "delta_y": -0.5, "delta_z": 2.0, "gripper": 1}, T, 0.4),
                               [0.01, -0.005, 0.01, 0, 0, 0, 0.4])
    assert mapping({"delta_x": 0, "delta_y": 0, "delta_z": 0, "gripper": 0}, T, 1.0)[6] == 0.0
    assert mapping({"delta_x": 0, "delta_y": 0, "delta_z": 0, "gripper": 2}, T, 0.0)[6] == 1.0


def test_lerobot_types_and_bad_teleop_settings_are_one_line(tmp_path):
    config = teleop_config("so101_leader", {"port": "/dev/ttyACM0"})
    assert config.port == "/dev/ttyACM0" and teleop_config("gamepad").type == "gamepad"
    with pytest.raises(ValueError, match="unknown teleoperator type 'so101_leadr'.*so101_leader"):
        teleop_config("so101_leadr")
    with pytest.raises(ValueError, match="teleoperator 'so101_leader': .*unexpected keyword argument 'prot'"):
        teleop_config("so101_leader", {"prot": "/dev/ttyACM0"})
    assert check_teleop({"type": "gamepad"})["mapping"] == "cartesian"
    assert check_teleop({"type": "koch_leader"})["mapping"] == "joint"
    with pytest.raises(ValueError, match="unknown key"):
        check_teleop({"type": "gamepad", "speed": 1})
    with pytest.raises(ValueError, match="not a leader recording"):
        make_teleoperator(teleop_config("harvest_bt_replay", {"path": str(tmp_path / "none.json")}))
    replay = {"type": "harvest_bt_replay", "config": {"path": "x.json"}}
    with pytest.raises(ValueError, match="one operator, one device"):
        collect(tmp_path / "d", 1, teleop=replay, workers=2, progress=False)
    with pytest.raises(ValueError, match="one source of actions"):
        collect(tmp_path / "d", 1, teleop=replay, offset=(0.0, 0.01), progress=False)
    assert not (tmp_path / "d").exists()


def test_the_replaying_leader_plays_attempt_by_attempt_and_holds_at_the_end(tmp_path):
    path = leader_recording(tmp_path / "leader.json", ["j1"], [np.array([[0.0], [0.1]]), np.array([[0.5]])],
                            [np.array([1.0, 0.0]), np.array([0.5])])
    leader = ReplayLeader(ReplayLeaderConfig(path=str(path)))
    leader.connect()
    assert leader.is_connected and set(leader.action_features) == {"j1.pos", "gripper.pos"}
    first = [leader.get_action() for _ in range(3)]
    assert [r["j1.pos"] for r in first] == pytest.approx([0.0, np.degrees(0.1), np.degrees(0.1)])
    assert [r["gripper.pos"] for r in first] == [100.0, 0.0, 0.0]
    leader.reset()
    leader.reset()  # past the last recording: the last again
    assert leader.get_action()["j1.pos"] == pytest.approx(np.degrees(0.5))


def _leader_from(dataset_root, kinematics):
    """The joints a leader arm of the follower's design read during a recorded demonstration: the
    commanded poses (the first state, then each action applied), through the follower's IK."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    frames = LeRobotDataset(REPO_ID, root=dataset_root).hf_dataset
    states = np.stack([frames[i]["observation.state"].numpy() for i in range(len(frames))]).astype(float)
    actions = np.stack([frames[i]["action"].numpy() for i in range(len(frames))]).astype(float)
    T = pose_to_matrix(states[0, :3], states[0, 3:6])
    q, joints = np.array(home_q(), float), []
    for action in actions:
        T = apply_action(T, action)
        q = kinematics.ik(T, q).q
        joints.append(q)
    return actions, np.stack(joints)


def test_collect_teleop_records_the_replayed_demonstration_and_it_trains(tmp_path, kinematics, capsys):
    demo = tmp_path / "demo"
    report = collect(demo, 1, seed=0, progress=False, image_shape=SHAPE, masks=False, detector=GROUND_TRUTH,
                     max_tries=1)
    assert report.kept == 1
    actions, joints = _leader_from(demo, kinematics)
    recording = leader_recording(tmp_path / "leader.json", kinematics.joint_names, [joints], [actions[:, 6]])

    teleop = tmp_path / "teleop"
    assert main(["collect", "--episodes", "1", "--out", str(teleop), "--seed", "0", "--detector", "ground_truth",
                 "--image-shape", "48", "64", "--no-masks", "--teleop", "harvest_bt_replay",
                 "--teleop-config", f"path={recording}"]) == 0
    assert "kept as episode 0" in capsys.readouterr().out
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ours = LeRobotDataset(REPO_ID, root=teleop)
    demo_features = LeRobotDataset(REPO_ID, root=demo).meta.features
    assert ours.meta.features == demo_features and ours.meta.total_episodes == 1
    replayed = np.stack([ours.hf_dataset[i]["action"].numpy() for i in range(len(ours.hf_dataset))])
    assert replayed.shape == actions.shape
    np.testing.assert_allclose(replayed, actions, atol=1e-3)  # the leader's joints, through FK, are the demo
    config = json.loads((teleop / "collect_config.json").read_text())
    assert config["teleop"] == {"type": "harvest_bt_replay", "mapping": "joint"}  # not the device's path or port

    from harvest_bt.learning.training.train import train
    from harvest_bt.policy.lerobot import LeRobotPolicy

    out = tmp_path / "policy"
    trained = train(teleop, REPO_ID, out, steps=2, batch_size=4, save_every=2, log_every=1, progress=False, **TINY)
    assert trained.step == 2 and np.isfinite(trained.final_loss)
    chunk = LeRobotPolicy.from_checkpoint(trained.checkpoint).predict(np.zeros((480, 640, 3), np.uint8),
                                                                      np.zeros(7), np.zeros(8))
    assert np.isfinite(chunk).all()
