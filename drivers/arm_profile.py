"""Any arm described by an ``arm.yaml``: the harvest tree's motion through Pinocchio IK and Ruckig to its
joint servo (``backend: harvest_bt.drivers.arm_profile:build``; trees/profiles/ur5-fake.yaml, panda-fake.yaml).

This is the profile a robot is brought up with (docs/design.md §6). The motion stack is the one the
simulated canopy uses (:class:`~harvest_bt.motion.executor.CartesianExecutor`), over the arm's own
URDF, TCP and camera frames; what differs is behind the :class:`~harvest_bt.interfaces.Arm` and
:class:`~harvest_bt.interfaces.Gripper` interfaces:

- ``adapter: {type: fake}`` — :class:`~.fake_arm.FakeArm`, which follows every setpoint and raises a
  protective stop on any that leaves the arm's limits; ``{type: "package.module:Class", ...}`` — the
  user's adapter for the real arm, constructed with the other keys as keyword arguments.
- ``gripper: {type: fake}`` — a gripper that grasps the scripted scene's fruit within ``grasp_radius``;
  or ``{type: "package.module:Class", ...}``.
- ``camera: {type: scene}`` — the scripted scene (:mod:`.mock.scene`: fruits, leaves, the bin) rendered
  from the arm's camera pose (FK · hand–eye, eq. 6), with a ground-truth detector and a referee;
  ``{type: realsense, ...}`` — a D405 (:class:`~.realsense.RealSenseCamera` options), with the learned
  detector and no referee.

Other ``config`` keys: ``arm`` (an arm.yaml path, or the name of a shipped arm: ``ur5``, ``panda``,
``harvest_arm``), ``scene`` (with ``camera.type: scene``), ``detector``, ``policy`` (``servo``: the
mock profile's straight-line servo; or ``demonstrator`` / ``act``, :mod:`.policies`), ``motion``
(executor options; ``workspace``: the TCP box, ``[[x, y, z], [x, y, z]]``), ``bin_position`` (the TCP
over the bin; reached by a joint-space move to the home posture turned by ``bin_yaw``).
"""

from __future__ import annotations

import importlib
import logging
from pathlib import Path
from typing import Any

import numpy as np

from harvest_bt.config_schema import Section, Variants, require, value
from harvest_bt.interfaces import Drivers, Policy
from harvest_bt.method.params import EXECUTION
from harvest_bt.motion.config import ARMS_DIR, load_arm
from harvest_bt.motion.executor import CartesianExecutor
from harvest_bt.motion.hand_eye import describe
from harvest_bt.motion.poses import turned_configuration

from .detectors import LEARNED_OPTIONS, make_learned_detector
from .fake_arm import FakeArm
from .look_profile import WallClock
from .mock.devices import HeldFruitCarrier, ManualClock, MockCamera, MockDetector, MockGripper, MockReferee, \
    ServoPolicy
from .mock.profile import SCENE_SPEC
from .mock.scene import MockScene
from .policies import DEMONSTRATOR_OPTIONS, make_policy

log = logging.getLogger("harvest_bt")

SERVO_POLICY_OPTIONS = Section({"chunk_size": value(int, 1), "step": value(float, 0.0, description="m per action")})

#: the arm profile's config (harvest_bt.config_schema): checked before any driver is built
CONFIG_SPEC = Section({
    "arm": value(str, description="an arm.yaml path, or a shipped arm's name"),
    "adapter": Section({"type": value(str), "servo_rate": value(float, 1.0, description="Hz"),
                        "tolerance": value(float, 0.0, description="of each limit, relative")}, open=True),
    "gripper": Section({"type": value(str), "grasp_radius": value(float, 0.0, description="m")}, open=True),
    "camera": Section({"type": value(str, choices=("scene", "realsense")), "width": value(int, 32),
                       "height": value(int, 32), "f": value(float, 1.0, description="px (scene camera)")},
                      open=True),
    "scene": SCENE_SPEC,
    "detector": Variants({"ground_truth": Section({"confidence": value(float, 0.0, 1.0)}),
                          "learned": LEARNED_OPTIONS}, default="ground_truth"),
    "policy": Variants({"servo": SERVO_POLICY_OPTIONS, "demonstrator": DEMONSTRATOR_OPTIONS,
                        "act": Section({"checkpoint": value(str)})}, default="servo"),
    "motion": Section(open=True),            # CartesianExecutor options, checked by it
    "bin_position": value(tuple[float, float, float], description="TCP over the bin (m, base frame)"),
    "bin_yaw": value(float, description="the home posture's turn about the base z to face the bin (rad)"),
})

#: the TCP box of an arm profile that gives none (m, base frame): a metre around the base, above it
DEFAULT_WORKSPACE = ([-1.0, -1.0, 0.02], [1.0, 1.0, 1.2])


def arm_yaml_path(name: str) -> Path:
    """``arm``'s arm.yaml: a shipped arm's name (a folder of ``harvest_bt/arms``) or a path."""
    shipped = ARMS_DIR / name / "arm.yaml"
    if "/" not in name and not name.endswith((".yaml", ".yml")) and shipped.is_file():
        return shipped
    path = Path(name).expanduser()
    if not path.is_file():
        names = sorted(p.name for p in ARMS_DIR.iterdir() if (p / "arm.yaml").is_file())
        raise ValueError(f"arm profile: arm {name!r} is neither an arm.yaml file nor a shipped arm "
                         f"({', '.join(names)})")
    return path


def _construct(entry: dict[str, Any], what: str, **builtin) -> Any:
    """``{type: "package.module:Class", ...}`` → Class(**rest); one-line ValueError when it cannot be."""
    options = {k: v for k, v in entry.items() if k != "type"}
    kind = entry.get("type")
    module_name, _, class_name = str(kind).partition(":")
    if not class_name:
        raise ValueError(f"arm profile: {what} type {kind!r} is neither {' nor '.join(map(repr, builtin))} "
                         "nor 'package.module:Class'")
    try:
        cls = getattr(importlib.import_module(module_name), class_name)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"arm profile: {what} type {kind!r} cannot be loaded: {exc}") from exc
    try:
        return cls(**options)
    except TypeError as exc:
        raise ValueError(f"arm profile: {what} {kind!r} does not take {sorted(options)}: {exc}") from exc


def _workspace(motion: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    box = motion.pop("workspace", DEFAULT_WORKSPACE)
    try:
        lo, hi = (np.asarray(corner, float).reshape(3) for corner in box)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"arm profile: motion.workspace must be [[x, y, z], [x, y, z]] (m), got {box!r}") from exc
    return lo, hi


def build(config: dict[str, Any], seed: int | None = None, *, control_rate: float = EXECUTION.control_rate,
          policy: Policy | None = None) -> Drivers:
    """The arm of ``config['arm']`` behind its adapter, with the scene or a RealSense camera (module doc).

    ``seed`` jitters the scene's fruits by up to ±1 cm, as in the mock profile."""
    require(config, CONFIG_SPEC, "arm profile")
    arm_description = load_arm(arm_yaml_path(str(config.get("arm", "ur5"))))
    arm_config, kinematics, limits = arm_description.config, arm_description.kinematics, arm_description.limits
    home = arm_description.home
    adapter = dict(config.get("adapter") or {"type": "fake"})
    camera_config = dict(config.get("camera") or {"type": "scene"})
    on_scene = camera_config.get("type", "scene") == "scene"

    fake = adapter.get("type", "fake") == "fake"
    clock = ManualClock() if fake else WallClock()
    if fake:
        unknown = set(adapter) - {"type", "servo_rate", "tolerance"}
        if unknown:
            raise ValueError(f"arm profile: the fake adapter takes servo_rate and tolerance, not {sorted(unknown)}")
        if "servo_rate" not in adapter and arm_config.servo_rate is None:
            raise ValueError(f"arm profile: the fake adapter needs a servo_rate (adapter.servo_rate, or "
                             f"servo_rate in {arm_config.path})")
        arm = FakeArm(kinematics.joint_names, limits, home, float(adapter.get("servo_rate", arm_config.servo_rate)),
                      clock=clock, tolerance=float(adapter.get("tolerance", 0.01)))
    else:
        arm = _construct(adapter, "adapter", fake=None)

    scene = None
    if on_scene:
        scene = MockScene.from_config(config.get("scene") or {})
        if seed is not None:
            rng = np.random.default_rng(seed)
            for fruit in scene.fruits:
                fruit.centre = fruit.centre + rng.uniform(-0.01, 0.01, 3)
    motion_options = dict(config.get("motion") or {})
    workspace = _workspace(motion_options)
    named = {"home": home}
    if config.get("bin_position") is not None:
        named["bin"] = turned_configuration(kinematics, home, config["bin_position"], float(config.get("bin_yaw", -np.pi / 2)),
                                            what="arm profile: bin_position")

    gripper_entry = dict(config.get("gripper") or {"type": "fake"})
    motion: CartesianExecutor
    if gripper_entry.get("type", "fake") == "fake":
        if scene is None:
            raise ValueError("arm profile: the fake gripper grasps the scripted scene's fruit: it needs camera.type scene")
        tcp = lambda: kinematics.fk(arm.joint_positions())[:3, 3]  # noqa: E731
        gripper = MockGripper(scene, tcp, grasp_radius=float(gripper_entry.get("grasp_radius", 0.02)))
    else:
        gripper = _construct(gripper_entry, "gripper", fake=None)
    motion = CartesianExecutor(kinematics, arm, gripper, limits, named_poses={}, named_configurations=named,
                               workspace=workspace, **{"control_rate": control_rate, **motion_options})
    log.info("arm %s (%s)%s", arm_config.path.parent.name, arm_config.path,
             "; " + describe(arm_config.hand_eye) if arm_config.hand_eye is not None else "")

    referee = None
    if on_scene:
        width, height = int(camera_config.get("width", 320)), int(camera_config.get("height", 240))
        f = float(camera_config.get("f", 215.0))
        K = np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])
        camera = MockCamera(scene, motion, clock, K, (height, width))
        detector_config = dict(config.get("detector") or {"type": "ground_truth"})
        if detector_config.get("type", "ground_truth") == "ground_truth":
            detector = MockDetector(scene, camera, confidence=float(detector_config.get("confidence", 0.9)))
        else:
            detector = make_learned_detector(detector_config)
        motion.step_observers.append(HeldFruitCarrier(scene, gripper, lambda: motion.ee_pose()[:3, 3]).observe)
        referee = MockReferee(scene, gripper, motion)
        motion.step_observers.append(referee.observe)
    else:
        from .realsense import RealSenseCamera

        camera = RealSenseCamera(**{k: v for k, v in camera_config.items() if k != "type"})
        detector_config = dict(config.get("detector") or {"type": "learned"})
        if detector_config.get("type") != "learned":
            raise ValueError("arm profile: a RealSense camera needs the learned detector (detector.type: learned)")
        detector = make_learned_detector(detector_config)

    if policy is None:
        policy_config = dict(config.get("policy") or {"type": "servo"})
        if policy_config.get("type", "servo") == "servo":
            policy = ServoPolicy(chunk_size=int(policy_config.get("chunk_size", 100)),
                                 step=float(policy_config.get("step", 0.01)))
        else:
            policy = make_policy(policy_config, motion.control_rate, 0 if seed is None else int(seed) + 3)
    return Drivers(clock=clock, camera=camera, arm=arm, gripper=gripper, detector=detector, policy=policy,
                   motion=motion, referee=referee, extras={"scene": scene, "arm_description": arm_description})
