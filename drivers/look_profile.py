"""Look only: a RealSense camera and the learned detector, no arm
(``backend: harvest_bt.drivers.look_profile:build``; trees/profiles/d405.yaml).

What a user with a wrist camera and no robot yet runs first: ``harvest-bt run look --profile d405``
on a live D405, or on a recording (``config: camera: {bag: FILE}``), writes for every frame the
overlay of the detections, harvest points, φ, J and the target the scheduler would choose.

``config`` keys: ``camera`` (:class:`~harvest_bt.drivers.realsense.RealSenseCamera` options:
``serial``, ``bag``, ``width``, ``height``, ``fps``, ``timeout_ms``, ``realtime_playback``),
``detector`` (``type: learned`` with a ``checkpoint``: :mod:`.detectors`) and ``mount`` (where the
camera is in the base frame: ``{position: [x, y, z], rpy: [roll, pitch, yaw]}`` in m and rad;
absent, the camera frame is the base frame). Nothing can move: the motion slot is a
:class:`FixedMount`, which reports the camera pose and refuses any motion with one line.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from harvest_bt.config_schema import Section, Variants, require, value
from harvest_bt.interfaces import Drivers, MotionStatus, Policy
from harvest_bt.method.params import EXECUTION

from .detectors import LEARNED_OPTIONS, make_learned_detector


class WallClock:
    """Seconds since the profile was built (a camera and no simulation: the run's clock is the wall's)."""

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._t0


class FixedMount:
    """The motion slot of a camera that does not move: ``camera_pose()`` is the mount, and so is
    ``ee_pose()`` (the scheduler's travel cost, eq. 8, is then measured from the camera). Every
    motion is refused (RuntimeError, one line): a look-only tree never moves."""

    def __init__(self, T_BC: np.ndarray) -> None:
        self.T_BC = np.asarray(T_BC, float)
        self.step_observers: list = []

    def camera_pose(self) -> np.ndarray:
        return self.T_BC.copy()

    def ee_pose(self) -> np.ndarray:
        return self.T_BC.copy()

    def _refuse(self, *args: Any, **kwargs: Any) -> MotionStatus:
        raise RuntimeError("the look-only profile has no arm: its trees may not move (use a perception tree, e.g. look)")

    named_pose = execute_action = start_move = step = hold = _refuse

    def reachable(self, pose: np.ndarray) -> bool:
        """No arm: no pose is reachable."""
        return False

    def stop(self) -> None:
        """Nothing moves, nothing to stop."""


def mount_pose(mount: Any) -> np.ndarray:
    """T_BC from the ``mount`` entry (one-line ValueError naming a bad value)."""
    if mount is None:
        return np.eye(4)
    if not isinstance(mount, dict) or set(mount) - {"position", "rpy"}:
        raise ValueError(f"look profile: mount must be {{position: [x, y, z], rpy: [roll, pitch, yaw]}}, got {mount!r}")
    from scipy.spatial.transform import Rotation

    values = {}
    for key in ("position", "rpy"):
        v = mount.get(key, [0.0, 0.0, 0.0])
        if (not isinstance(v, (list, tuple)) or len(v) != 3
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and np.isfinite(x) for x in v)):
            raise ValueError(f"look profile: mount {key} must be three finite numbers, got {v!r}")
        values[key] = np.asarray(v, float)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", values["rpy"]).as_matrix()
    T[:3, 3] = values["position"]
    return T


#: the look profile's config (harvest_bt.config_schema): checked before any driver is built; the
#: detector is a learned one (a ground-truth detector needs the sim)
CONFIG_SPEC = Section({
    "camera": Section({"serial": value(str | None), "width": value(int, 32), "height": value(int, 32),
                       "fps": value(int, 1), "bag": value(str | None, description="a recording to play"),
                       "timeout_ms": value(int, 1), "realtime_playback": value(bool)}),
    "detector": Variants({"learned": LEARNED_OPTIONS}, default="learned"),
    "mount": Section({"position": value(tuple[float, float, float], description="m, base frame"),
                      "rpy": value(tuple[float, float, float], description="rad")}),
})


def build(config: dict[str, Any], seed: int | None = None, *, control_rate: float = EXECUTION.control_rate,
          policy: Policy | None = None) -> Drivers:
    """The camera, the learned detector and the fixed mount; no arm, gripper, policy or referee."""
    require(config, CONFIG_SPEC, "look profile")
    from .realsense import RealSenseCamera

    camera_options = dict(config.get("camera") or {})
    detector_config = dict(config.get("detector") or {"type": "learned"})
    mount = mount_pose(config.get("mount"))
    detector = make_learned_detector(detector_config)
    clock = WallClock()
    camera = RealSenseCamera(**camera_options)
    return Drivers(clock=clock, camera=camera, detector=detector, motion=FixedMount(mount))
