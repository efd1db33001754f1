"""Builds the mock drivers of a profile (``backend: harvest_bt.drivers.mock.profile:build``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from harvest_bt.config_schema import Section, require, value
from harvest_bt.interfaces import Drivers, Policy
from harvest_bt.method.params import EXECUTION
from harvest_bt.method.transforms import matrix_to_rotvec, pose_to_matrix

from .devices import (R_FORWARD, ManualClock, MockArm, MockCamera, MockDetector, MockGripper, MockMotion,
                      MockReferee, ServoPolicy)
from .scene import MockScene


#: a scripted scene (:meth:`MockScene.from_config`): fruits, leaves, scripted misses, the bin
SCENE_SPEC = Section({"fruits": value(list), "leaves": value(list | None), "dropouts": value(dict),
                      "bin_centre": value(tuple[float, float, float], description="m, base frame")})

#: the mock profile's config (harvest_bt.config_schema): checked before any driver is built
CONFIG_SPEC = Section({
    "camera": Section({"width": value(int, 32), "height": value(int, 32), "f": value(float, 1.0, description="px"),
                       "hand_eye_translation": value(tuple[float, float, float], description="m, TCP frame")}),
    "home": value(tuple[float, float, float], description="TCP position at home (m)"),
    "policy": Section({"chunk_size": value(int, 1), "step": value(float, 0.0, description="m per action")}),
    "confidence": value(float, 0.0, 1.0),
    "grasp_radius": value(float, 0.0, description="m"),
    "lost_frames": value(list[int], description="capture indices that return no frame"),
    "scene": SCENE_SPEC,
})


def build(config: dict[str, Any], seed: int | None = None, *, control_rate: float = EXECUTION.control_rate,
          policy: Policy | None = None) -> Drivers:
    """Mock drivers on one scripted scene; ``seed`` jitters the fruit positions by up to ±1 cm.

    ``control_rate`` is the tree's (Hz); ``policy``, when given, replaces the servo policy."""
    require(config, CONFIG_SPEC, "mock profile")
    scene = MockScene.from_config(config.get("scene", {}))
    if seed is not None:
        rng = np.random.default_rng(seed)
        for fruit in scene.fruits:
            fruit.centre = fruit.centre + rng.uniform(-0.01, 0.01, 3)
    cam = config.get("camera", {})
    width, height = int(cam.get("width", 320)), int(cam.get("height", 240))
    f = float(cam.get("f", 215.0))
    K = np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])
    T_EC = pose_to_matrix(np.asarray(cam.get("hand_eye_translation", [0.0, -0.04, -0.06]), float), np.zeros(3))
    home = pose_to_matrix(np.asarray(config.get("home", [0.30, 0.0, 0.45]), float), matrix_to_rotvec(R_FORWARD))

    clock = ManualClock()
    arm = MockArm(np.concatenate([home[:3, 3], matrix_to_rotvec(R_FORWARD)]))
    tcp = lambda: arm.joint_positions()[:3]  # noqa: E731
    gripper = MockGripper(scene, tcp, grasp_radius=float(config.get("grasp_radius", 0.02)))
    motion = MockMotion(arm, gripper, clock, scene, home=home, T_EC=T_EC,
                        control_rate=float(control_rate))
    camera = MockCamera(scene, motion, clock, K, (height, width),
                        lost_frames=set(config.get("lost_frames", [])))
    detector = MockDetector(scene, camera, confidence=float(config.get("confidence", 0.9)))
    if policy is None:
        pol = config.get("policy", {})
        policy = ServoPolicy(chunk_size=int(pol.get("chunk_size", 100)), step=float(pol.get("step", 0.01)))
    referee = MockReferee(scene, gripper, motion)
    motion.step_observers.append(referee.observe)
    return Drivers(clock=clock, camera=camera, arm=arm, gripper=gripper, detector=detector, policy=policy,
                   motion=motion, referee=referee, extras={"scene": scene})
