"""The arm's description: ``arm.yaml`` (what URDF cannot hold) and the joint limits the motion layer obeys.

``arm.yaml`` names the URDF beside it, the arm joints in URDF order, the gripper joint and its travel,
and per-joint acceleration and jerk limits. Position and velocity limits stay in the URDF, the one
description shared by MuJoCo and Pinocchio; :class:`ArmLimits` joins both sources for the smoother.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import yaml

if TYPE_CHECKING:
    from .kinematics import ArmKinematics


#: The arm descriptions shipped with harvest-bt: one folder per arm with its URDF and ``arm.yaml``.
ARMS_DIR = Path(__file__).resolve().parent.parent / "arms"


def default_arm_yaml() -> Path:
    """The ``arm.yaml`` of the shipped harvest arm (``harvest_bt/arms/harvest_arm/``), the one the
    simulated canopy builds its MuJoCo world from."""
    return ARMS_DIR / "harvest_arm" / "arm.yaml"


@dataclass(frozen=True)
class ArmConfig:
    """The contents of ``arm.yaml``, validated; ``urdf`` is resolved relative to the YAML file."""

    path: Path
    urdf: Path
    arm_joints: list[str]
    gripper_joint: str
    gripper_max_opening: float
    max_acceleration: np.ndarray
    max_jerk: np.ndarray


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

    gripper_joint = need("gripper_joint")
    if not isinstance(gripper_joint, str) or not gripper_joint or gripper_joint in joints:
        raise bad("gripper_joint", "must be a joint name that is not an arm joint")

    opening = need("gripper_max_opening")
    if (isinstance(opening, bool) or not isinstance(opening, (int, float)) or not math.isfinite(opening)
            or opening <= 0):
        raise bad("gripper_max_opening", "must be a positive number (m)")

    def per_joint(key: str) -> np.ndarray:
        values = need(key)
        if (not isinstance(values, list) or len(values) != len(joints)
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)):
            raise bad(key, f"must be a list of {len(joints)} numbers, one per arm joint")
        array = np.asarray(values, dtype=float)
        if not np.all(np.isfinite(array)) or np.any(array <= 0):
            raise bad(key, "must hold positive finite numbers")
        return array

    return ArmConfig(path=path, urdf=urdf, arm_joints=list(joints), gripper_joint=gripper_joint,
                     gripper_max_opening=float(opening), max_acceleration=per_joint("max_acceleration"),
                     max_jerk=per_joint("max_jerk"))
