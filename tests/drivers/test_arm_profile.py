"""The arm profile: the harvest tree's motion on the UR5 and the Panda (shipped URDFs) against the fake
arm adapter, a user's own adapter class loaded by name, and one-line errors for a bad arm entry."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from harvest_bt.cli import main
from harvest_bt.drivers.arm_profile import build
from harvest_bt.drivers.fake_arm import FakeArm
from harvest_bt.drivers.profiles import load_profile
from harvest_bt.motion.config import ARMS_DIR, load_arm
from harvest_bt.session import Session


@pytest.mark.parametrize("name, joints", [("ur5-fake", 6), ("panda-fake", 7)])
def test_the_harvest_tree_runs_on_the_arm_against_the_fake_adapter(name, joints, tmp_path, capsys):
    out = tmp_path / name
    assert main(["run", "harvest", "--profile", name, "--out", str(out), "--seed", "3"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    attempts = json.loads((out / "attempts.json").read_text())
    assert summary["drivers"]["arm"] == "FakeArm" and summary["drivers"]["motion"] == "CartesianExecutor"
    assert summary["fruits_left"] == [] and attempts and all(a["success"] for a in attempts)
    trace = np.load(out / "trace.npz")
    assert trace["q"].shape[1] == joints


def test_every_setpoint_of_a_run_is_within_the_limits():
    session = Session.create("harvest", "panda-fake")
    with session.drivers(seed=0) as drivers:
        session.run(drivers)
        arm = drivers.arm
        assert isinstance(arm, FakeArm) and arm.setpoints > 10_000
        assert not arm.violations and max(arm.peak.values()) <= 1.01
        assert drivers.referee.fruits_left() == []


class RecordingArm(FakeArm):
    """A user's adapter: what harvest-bt sees of a real arm is this interface."""

    def __init__(self, host: str) -> None:
        arm = load_arm(ARMS_DIR / "ur5" / "arm.yaml")
        super().__init__(arm.kinematics.joint_names, arm.limits, arm.home, 125.0)
        self.host = host


def _config(**edits):
    config = dict(load_profile("ur5-fake").config)
    config.update(edits)
    return config


def test_a_user_adapter_is_constructed_from_its_class_path():
    drivers = build(_config(adapter={"type": f"{__name__}:RecordingArm", "host": "192.168.1.10"}))
    assert type(drivers.arm).__name__ == "RecordingArm" and drivers.arm.host == "192.168.1.10"
    assert drivers.motion.arm is drivers.arm


@pytest.mark.parametrize("edit, message", [
    ({"arm": "ur7"}, "arm 'ur7' is neither an arm.yaml file nor a shipped arm (harvest_arm, panda, ur5)"),
    ({"adapter": {"type": "no_such_module:Arm"}}, "adapter type 'no_such_module:Arm' cannot be loaded"),
    ({"adapter": {"type": "ur_rtde"}}, "adapter type 'ur_rtde' is neither 'fake' nor 'package.module:Class'"),
    ({"adapter": {"type": f"{__name__}:RecordingArm", "port": 1}}, "does not take ['port']"),
    ({"bin_position": [0.0, -1.5, 0.5]}, "bin_position [0.0, -1.5, 0.5] is out of the arm's reach"),
    ({"camera": {"type": "realsense"}, "detector": {"type": "learned"}, "gripper": {"type": "fake"}},
     "the fake gripper grasps the scripted scene's fruit"),
])
def test_bad_entries_are_one_line(edit, message):
    with pytest.raises(ValueError) as info:
        build(_config(**edit))
    assert message in str(info.value) and "\n" not in str(info.value)


def test_an_arm_yaml_path_is_taken_and_a_bad_one_is_refused_in_one_line(tmp_path, capsys):
    arm_dir = tmp_path / "my_ur5"
    arm_dir.mkdir()
    for name in ("ur5_robot.urdf", "hand_eye.yaml"):
        (arm_dir / name).write_text((ARMS_DIR / "ur5" / name).read_text())
    text = (ARMS_DIR / "ur5" / "arm.yaml").read_text().replace("tcp_frame: tool0", "tcp_frame: tool_0")
    (arm_dir / "arm.yaml").write_text(text)
    profile = yaml.safe_load(load_profile("ur5-fake").path.read_text())
    profile["config"]["arm"] = str(arm_dir / "arm.yaml")
    path = tmp_path / "my.yaml"
    path.write_text(yaml.safe_dump(profile))
    assert main(["run", "harvest", "--profile", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"harvest-bt: error: {arm_dir / 'arm.yaml'}: key 'tcp_frame': the URDF has no frame 'tool_0' "
                   "(did you mean tool0?)"]
