"""The arm's description: ``arm.yaml`` (what URDF cannot hold) and the joint limits the motion layer obeys.

``arm.yaml`` names the URDF beside it, the arm joints in URDF order, the TCP frame E, the camera
(a URDF frame, or a hand–eye calibration as numbers: :mod:`.hand_eye`), the gripper joint and its
travel (or none, for a gripper the URDF does not model), an optional home configuration and servo
rate, and
per-joint acceleration and jerk limits (docs/design.md §3). Position and velocity limits stay in the
URDF, the one description shared by MuJoCo and Pinocchio; :class:`ArmLimits` joins both sources for
the smoother. :func:`load_arm` reads all of it and checks every name against the URDF, with one-line
errors naming arm.yaml and the key.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import yaml

from .hand_eye import HandEye, parse_hand_eye

if TYPE_CHECKING:
    from .kinematics import ArmKinematics


#: the TCP and camera frames of an arm.yaml that names none (those of the shipped harvest arm)
DEFAULT_TCP_FRAME = "tcp"
DEFAULT_CAMERA_FRAME = "camera_optical"

#: The arm descriptions shipped with harvest-bt: one folder per arm with its URDF and ``arm.yaml``.
ARMS_DIR = Path(__file__).resolve().parent.parent / "arms"


def default_arm_yaml() -> Path:
    """The ``arm.yaml`` of the shipped harvest arm (``harvest_bt/arms/harvest_arm/``), the one the
    simulated canopy builds its MuJoCo world from."""
    return ARMS_DIR / "harvest_arm" / "arm.yaml"


@dataclass(frozen=True)
class ArmConfig:
    """The contents of ``arm.yaml``, validated; ``urdf`` is resolved relative to the YAML file.

    ``camera_frame`` is None when ``hand_eye`` gives the camera; ``gripper_joint`` (and its
    ``gripper_max_opening``) None when the URDF does not model the gripper; ``home`` None when
    arm.yaml names no home configuration."""

    path: Path
    urdf: Path
    arm_joints: list[str]
    gripper_joint: str | None
    gripper_max_opening: float | None
    max_acceleration: np.ndarray
    max_jerk: np.ndarray
    tcp_frame: str = DEFAULT_TCP_FRAME
    camera_frame: str | None = DEFAULT_CAMERA_FRAME
    hand_eye: HandEye | None = None
    home: np.ndarray | None = None
    servo_rate: float | None = None


@dataclass(frozen=True)
class ArmLimits:
    """Per-joint limits in URDF joint order: position and velocity (URDF), acceleration and jerk (arm.yaml)."""

    lower: np.ndarray
    upper: np.ndarray
    max_velocity: np.ndarray
    max_acceleration: np.ndarray
    max_jerk: np.ndarray

    @classmethod
    def from_config(cls, config: ArmConfig, kinematics: ArmKinematics) -> ArmLimits:
        """Join the URDF limits held by ``kinematics`` with the acceleration and jerk of ``config``."""
        if list(kinematics.joint_names) != list(config.arm_joints):
            raise ValueError(f"{config.path}: arm_joints {config.arm_joints} do not match the kinematic "
                             f"model's joints {kinematics.joint_names}")
        return cls(lower=kinematics.lower.copy(), upper=kinematics.upper.copy(),
                   max_velocity=kinematics.velocity_limits.copy(),
                   max_acceleration=config.max_acceleration.copy(), max_jerk=config.max_jerk.copy())


#: the keys of arm.yaml
KEYS = {"urdf", "arm_joints", "tcp_frame", "camera_frame", "hand_eye", "gripper_joint", "gripper_max_opening",
        "home", "servo_rate", "max_acceleration", "max_jerk"}


def load_arm_config(path: str | Path | None = None) -> ArmConfig:
    """Read and validate ``arm.yaml`` (default: the shipped one).

    A missing or bad value raises ValueError naming the file and the key.
    """
    path = Path(path) if path is not None else default_arm_yaml()
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML ({exc})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping of keys, got {type(data).__name__}")

    def need(key: str):
        if key not in data:
            raise ValueError(f"{path}: missing key {key!r}")
        return data[key]

    def bad(key: str, why: str) -> ValueError:
        return ValueError(f"{path}: key {key!r} {why} (got {data.get(key)!r})")

    urdf_name = need("urdf")
    if not isinstance(urdf_name, str) or not urdf_name:
        raise bad("urdf", "must be a file name")
    urdf = (path.parent / urdf_name).resolve()
    if not urdf.is_file():
        raise bad("urdf", f"names no file ({urdf} does not exist)")

    joints = need("arm_joints")
    if (not isinstance(joints, list) or not joints or not all(isinstance(j, str) and j for j in joints)
            or len(set(joints)) != len(joints)):
        raise bad("arm_joints", "must be a non-empty list of distinct joint names")

    unknown = set(data) - KEYS
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {sorted(unknown)} (allowed: {', '.join(sorted(KEYS))})")

    gripper_joint = need("gripper_joint")
    if gripper_joint is not None and (not isinstance(gripper_joint, str) or not gripper_joint
                                      or gripper_joint in joints):
        raise bad("gripper_joint", "must be a joint name that is not an arm joint, or null (no gripper in the URDF)")

    opening = data.get("gripper_max_opening")
    if gripper_joint is not None or opening is not None:
        if (isinstance(opening, bool) or not isinstance(opening, (int, float)) or not math.isfinite(opening)
                or opening <= 0):
            raise bad("gripper_max_opening", "must be a positive number (m), the gripper joint's travel at g = 1")

    def frame_name(key: str, default: str | None) -> str | None:
        name = data.get(key, default)
        if name is not None and (not isinstance(name, str) or not name):
            raise bad(key, "must be a URDF frame (link) name")
        return name

    tcp_frame = frame_name("tcp_frame", DEFAULT_TCP_FRAME)
    hand_eye = None
    if data.get("hand_eye") is not None:
        if data.get("camera_frame") is not None:
            raise ValueError(f"{path}: give the camera as camera_frame or as hand_eye, not both")
        hand_eye = parse_hand_eye(data["hand_eye"], path.parent, f"{path}: key 'hand_eye'")
        camera_frame = None
    else:
        camera_frame = frame_name("camera_frame", DEFAULT_CAMERA_FRAME)

    def per_joint(key: str) -> np.ndarray:
        values = need(key)
        if (not isinstance(values, list) or len(values) != len(joints)
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)):
            raise bad(key, f"must be a list of {len(joints)} numbers, one per arm joint")
        array = np.asarray(values, dtype=float)
        if not np.all(np.isfinite(array)) or np.any(array <= 0):
            raise bad(key, "must hold positive finite numbers")
        return array

    home = None
    if data.get("home") is not None:
        home = data["home"]
        if (not isinstance(home, list) or len(home) != len(joints)
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in home)):
            raise bad("home", f"must be a list of {len(joints)} finite joint positions (rad or m), one per arm joint")
        home = np.asarray(home, dtype=float)

    servo_rate = data.get("servo_rate")
    if servo_rate is not None and (isinstance(servo_rate, bool) or not isinstance(servo_rate, (int, float))
                                   or not math.isfinite(servo_rate) or servo_rate <= 0):
        raise bad("servo_rate", "must be a positive number (Hz), the rate the arm's controller takes setpoints at")

    return ArmConfig(path=path, urdf=urdf, arm_joints=list(joints), gripper_joint=gripper_joint,
                     servo_rate=None if servo_rate is None else float(servo_rate),
                     gripper_max_opening=None if opening is None else float(opening),
                     max_acceleration=per_joint("max_acceleration"), max_jerk=per_joint("max_jerk"),
                     tcp_frame=tcp_frame, camera_frame=camera_frame, hand_eye=hand_eye, home=home)


@dataclass(frozen=True)
class Arm:
    """An arm described by ``arm.yaml``: the config, the kinematics built from its URDF, and the limits."""

    config: ArmConfig
    kinematics: ArmKinematics
    limits: ArmLimits

    @property
    def home(self) -> np.ndarray:
        """The home configuration: arm.yaml's ``home``, else the kinematics' mid-range rest posture."""
        return (self.config.home if self.config.home is not None else self.kinematics.rest).copy()


def load_arm(path: str | Path | None = None) -> Arm:
    """Read ``arm.yaml`` (default: the shipped one), build the kinematics from its URDF and check every
    name and number against it: the joints, ``tcp_frame``, ``camera_frame`` or ``hand_eye.parent``,
    ``gripper_joint`` and ``home`` (within the joint limits). ValueError, one line naming the file and key.
    """
    from .kinematics import ArmKinematics, urdf_frames, urdf_joint_names

    config = load_arm_config(path)
    where = config.path
    try:
        frames = urdf_frames(config.urdf)
    except ValueError as exc:
        raise ValueError(f"{where}: key 'urdf': {exc}") from exc

    def check_frame(key: str, name: str) -> None:
        if name not in frames:
            close = difflib.get_close_matches(name, frames, n=3)
            hint = f"did you mean {', '.join(close)}?" if close else f"it has {len(frames)} frames, e.g. {', '.join(frames[-6:])}"
            raise ValueError(f"{where}: key {key!r}: the URDF has no frame {name!r} ({hint})")

    check_frame("tcp_frame", config.tcp_frame)
    if config.camera_frame is not None:
        check_frame("camera_frame", config.camera_frame)
    if config.hand_eye is not None and config.hand_eye.parent is not None:
        check_frame("hand_eye.parent", config.hand_eye.parent)
    if config.gripper_joint is not None:
        joints = urdf_joint_names(config.urdf)
        if config.gripper_joint not in joints:
            close = difflib.get_close_matches(config.gripper_joint, joints, n=3)
            raise ValueError(f"{where}: key 'gripper_joint': the URDF has no joint {config.gripper_joint!r} "
                             f"({'did you mean ' + ', '.join(close) + '?' if close else 'movable joints: ' + ', '.join(joints)})")
    try:
        kinematics = ArmKinematics.from_urdf(config.urdf, config.arm_joints, config.tcp_frame,
                                             config.camera_frame, hand_eye=config.hand_eye)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from exc
    limits = ArmLimits.from_config(config, kinematics)
    if config.home is not None:
        outside = [name for name, q, lo, hi in zip(config.arm_joints, config.home, limits.lower, limits.upper)
                   if not lo <= q <= hi]
        if outside:
            raise ValueError(f"{where}: key 'home': joint(s) {outside} outside the URDF's limits")
    return Arm(config=config, kinematics=kinematics, limits=limits)
