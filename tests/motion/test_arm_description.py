"""arm.yaml's frames and calibration: the TCP and camera frames, a hand–eye transform given as numbers
(inline in any of its rotation forms, or an easy_handeye file), the gripper joint and home, each checked
against the URDF with one line naming arm.yaml and the key."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from harvest_bt.motion.config import ARMS_DIR, load_arm
from harvest_bt.motion.hand_eye import describe, parse_hand_eye

HARVEST_ARM = ARMS_DIR / "harvest_arm"


def _arm_yaml(tmp_path, **edits) -> object:
    """The shipped harvest arm's arm.yaml with ``edits`` (None removes a key), written beside its URDF."""
    data = yaml.safe_load((HARVEST_ARM / "arm.yaml").read_text())
    for key, value in edits.items():
        if value is None:
            data.pop(key, None)
        else:
            data[key] = value
    (tmp_path / "harvest_arm.urdf").write_text((HARVEST_ARM / "harvest_arm.urdf").read_text())
    path = tmp_path / "arm.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_the_harvest_arm_keeps_its_urdf_frames():
    arm = load_arm()
    assert (arm.config.tcp_frame, arm.config.camera_frame, arm.config.hand_eye) == ("tcp", "camera_optical", None)
    assert arm.config.gripper_joint == "finger_left_joint" and np.array_equal(arm.home, arm.kinematics.rest)


def test_a_hand_eye_calibration_replaces_the_urdf_camera(tmp_path):
    """The URDF's own camera placement, given as numbers, gives the same camera pose at any q."""
    urdf_arm = load_arm()
    T_EC = urdf_arm.kinematics.hand_eye
    quaternion = Rotation.from_matrix(T_EC[:3, :3]).as_quat().tolist()
    path = _arm_yaml(tmp_path, camera_frame=None, hand_eye={"translation": T_EC[:3, 3].tolist(), "quaternion": quaternion})
    calibrated = load_arm(path)
    q = np.array([0.3, -0.4, 0.5, 0.2, -0.6, 0.1])
    np.testing.assert_allclose(calibrated.kinematics.camera_pose(q), urdf_arm.kinematics.camera_pose(q), atol=1e-12)
    assert calibrated.kinematics.camera_frame == "hand_eye_camera"
    assert "turned" in describe(calibrated.config.hand_eye) and str(path) in describe(calibrated.config.hand_eye)


def test_the_rotation_forms_and_an_easy_handeye_file_agree(tmp_path):
    R = Rotation.from_euler("xyz", [0.1, -0.2, -math.pi / 2])
    t = [-0.05, 0.01, -0.02]
    qx, qy, qz, qw = R.as_quat()
    (tmp_path / "calib.yaml").write_text(yaml.safe_dump({
        "eye_on_hand": True, "robot_effector_frame": "tcp", "tracking_base_frame": "camera_color_optical_frame",
        "transformation": {"x": t[0], "y": t[1], "z": t[2], "qx": float(qx), "qy": float(qy), "qz": float(qz),
                           "qw": float(qw)}}))
    forms = [{"translation": t, "quaternion": R.as_quat().tolist()},
             {"translation": t, "rpy": [0.1, -0.2, -math.pi / 2]},
             {"translation": t, "rotation": R.as_matrix().tolist()},
             "calib.yaml"]
    transforms = [parse_hand_eye(form, tmp_path, "arm.yaml: key 'hand_eye'").T for form in forms]
    for T in transforms[1:]:
        np.testing.assert_allclose(T, transforms[0], atol=1e-12)
    assert parse_hand_eye("calib.yaml", tmp_path, "x").parent == "tcp"


def test_a_parent_frame_places_the_camera_from_that_frame(tmp_path):
    """Given from the last link instead of the TCP, the same camera comes out where the URDF has it."""
    urdf_arm = load_arm()
    model = urdf_arm.kinematics.model
    link6 = model.frames[model.getFrameId("link6")].placement
    cam = model.frames[model.getFrameId("camera_optical")].placement
    T = (link6.inverse() * cam).homogeneous
    path = _arm_yaml(tmp_path, camera_frame=None,
                     hand_eye={"parent": "link6", "translation": T[:3, 3].tolist(), "rotation": T[:3, :3].tolist()})
    q = np.array([-0.2, 0.4, -0.3, 0.5, 0.6, -0.7])
    np.testing.assert_allclose(load_arm(path).kinematics.camera_pose(q), urdf_arm.kinematics.camera_pose(q), atol=1e-12)


@pytest.mark.parametrize("edits, message", [
    ({"tcp_frame": "tcp_link"}, "key 'tcp_frame': the URDF has no frame 'tcp_link' (did you mean tcp"),
    ({"camera_frame": "camera"}, "key 'camera_frame': the URDF has no frame 'camera' (did you mean"),
    ({"gripper_joint": "finger_joint"}, "key 'gripper_joint': the URDF has no joint 'finger_joint' (did you mean"),
    ({"home": [0, 0, 0, 0, 0, 4.0]}, "key 'home': joint(s) ['joint6'] outside the URDF's limits"),
    ({"home": [0, 0, 0]}, "key 'home' must be a list of 6 finite joint positions"),
    ({"servo_rate": 0}, "key 'servo_rate' must be a positive number (Hz)"),
    ({"tool_frame": "tcp"}, "unknown key(s) ['tool_frame']"),
    ({"camera_frame": "camera_optical", "hand_eye": {"translation": [0, 0, 0], "rpy": [0, 0, 0]}},
     "give the camera as camera_frame or as hand_eye, not both"),
    ({"camera_frame": None, "hand_eye": {"translation": [0, 0, 0.1], "quaternion": [0, 0, 0, 2]}},
     "quaternion [x, y, z, w] must have unit norm"),
    ({"camera_frame": None, "hand_eye": {"translation": [0, -50, 40], "rpy": [0, 0, 0]}},
     "is over 1 m from the parent frame: metres expected (a calibration in mm?)"),
    ({"camera_frame": None, "hand_eye": {"translation": [0, 0, 0], "rpy": [0, 0, 0], "quaternion": [0, 0, 0, 1]}},
     "give exactly one of quaternion, rpy, rotation (got ['quaternion', 'rpy'])"),
    ({"camera_frame": None, "hand_eye": {"translation": [0, 0, 0], "rotation": [[1, 0, 0], [0, 1, 0], [0, 0.5, 1]]}},
     "rotation is not a rotation matrix"),
    ({"camera_frame": None, "hand_eye": {"rpy": [0, 0, 0]}}, "missing translation [x, y, z] (m)"),
    ({"camera_frame": None, "hand_eye": "calibration.yaml"}, "key 'hand_eye': names no file"),
    ({"camera_frame": None, "hand_eye": {"parent": "flange", "translation": [0, 0, 0], "rpy": [0, 0, 0]}},
     "key 'hand_eye.parent': the URDF has no frame 'flange'"),
    ({"gripper_max_opening": None}, "key 'gripper_max_opening' must be a positive number (m)"),
])
def test_bad_entries_name_the_file_and_key_in_one_line(tmp_path, edits, message):
    path = _arm_yaml(tmp_path, **edits)
    with pytest.raises(ValueError) as info:
        load_arm(path)
    text = str(info.value)
    assert message in text and text.startswith(str(path)) and "\n" not in text


def test_an_eye_on_base_calibration_is_refused(tmp_path):
    (tmp_path / "calib.yaml").write_text(yaml.safe_dump({
        "eye_on_hand": False, "transformation": {"x": 0, "y": 0, "z": 0, "qx": 0, "qy": 0, "qz": 0, "qw": 1}}))
    with pytest.raises(ValueError, match="eye-on-base calibration"):
        load_arm(_arm_yaml(tmp_path, camera_frame=None, hand_eye="calib.yaml"))


def test_an_arm_without_a_gripper_joint_needs_no_travel(tmp_path):
    path = _arm_yaml(tmp_path, gripper_max_opening=None)
    path.write_text(path.read_text().replace("gripper_joint: finger_left_joint", "gripper_joint: null"))
    arm = load_arm(path)
    assert arm.config.gripper_joint is None and arm.config.gripper_max_opening is None
