"""Builds the sim drivers of a profile (``backend: harvest_bt.drivers.sim.profile:build``).

``config`` keys (all optional; see trees/profiles/sim.yaml): ``layout`` (a preset name; with a run
seed and no layout, a layout is generated from the seed), ``layout_params`` (without a preset: the
generator's arguments for that layout, :data:`~.generator.GENERATOR_PARAMS`), ``layout_variant`` (0: the preset itself;
n ≥ 1: another layout of the preset's kind, :func:`~.presets.preset_variant`), ``timestep``, ``servo_rate``, ``camera``
(:class:`~.render.CameraConfig` fields), ``detector`` (``type: learned`` with a ``checkpoint``, or
``type: ground_truth`` with :class:`~.devices.SimGroundTruthDetector` options: :mod:`harvest_bt.drivers.detectors`), ``lost_frame_rate``, ``policy`` (``type: act`` with a ``checkpoint``, or ``type: demonstrator``),
``demonstrator`` (:class:`~harvest_bt.drivers.demonstrator.ScriptedDemonstrator` options), ``appearance``
(a randomised look: ``seed`` and :class:`~.appearance.AppearanceRanges` entries; absent: the default
look), ``randomisation`` (render-frames' scene randomisation instead of ``appearance``: ``seed`` and
``ranges``, :class:`~.randomisation.RandomisationRanges` entries; textures, lights, shadows, render-only
scenery and hard negatives, the physics unchanged), ``motion``
(:class:`~harvest_bt.motion.executor.CartesianExecutor` options), ``bin_position``. :data:`CONFIG_SPEC`
holds their types and ranges; the profile is checked against it before anything is built.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any

import numpy as np

from harvest_bt.config_schema import Section, require, value
from harvest_bt.drivers.detectors import DETECTOR_SPEC, make_sim_detector
from harvest_bt.drivers.policies import DEMONSTRATOR_OPTIONS, POLICY_SPEC, make_policy
from harvest_bt.motion.config import load_arm
from harvest_bt.motion.executor import CartesianExecutor
from harvest_bt.motion.kinematics import ArmKinematics
from harvest_bt.motion.poses import turned_configuration
from harvest_bt.interfaces import Drivers, Policy
from harvest_bt.method.params import EXECUTION

from .appearance import appearance_from_config, randomised_layout
from .devices import SimArm, SimCamera, SimClock, SimGripper, SimReferee
from .generator import GENERATOR_PARAMS, generate_layout
from .home import home_q
from .presets import list_layouts, preset_variant
from .render import CameraConfig, SimRenderer
from .scene_draw import scene_from_config
from .world import SimWorld

#: the sim profile's config (harvest_bt.config_schema): checked before any driver is built
CONFIG_SPEC = Section({
    "layout": value(str | None, choices=(*list_layouts(), None), description="a named layout; null: generated"),
    "layout_params": Section(open=True),     # the generator's arguments, checked by generate_layout
    "layout_variant": value(int | None, 0),
    "timestep": value(float, 1e-5, 0.01, description="physics step (s)"),
    "servo_rate": value(float, 1.0, description="Hz"),
    "camera": Section({
        "width": value(int, 32), "height": value(int, 32), "fx": value(float, 1.0), "fy": value(float, 1.0),
        "cx": value(float), "cy": value(float), "near": value(float, 0.0), "far": value(float, 0.0),
        "depth_noise": value(float, 0.0), "edge_holes": value(int, 0), "edge_threshold": value(float, 0.0),
        "dropout": value(float, 0.0, 1.0), "seed": value(int, 0)}),
    "detector": DETECTOR_SPEC,
    "appearance": Section(open=True),        # seed and AppearanceRanges entries, checked by appearance_from_config
    "randomisation": Section(open=True),     # seed and ranges (RandomisationRanges), checked by scene_from_config
    "lost_frame_rate": value(float, 0.0, 1.0, description="probability that a capture returns no frame"),
    "policy": POLICY_SPEC,
    "demonstrator": DEMONSTRATOR_OPTIONS,
    "motion": Section(open=True),            # CartesianExecutor options, checked by it
    "bin_position": value(tuple[float, float, float], description="TCP over the bin (m, base frame)"),
})

# Over the bin: the home configuration turned to face −y (joint1 − π/2), reaching out over the bin's
# centre 25 cm above its rim; the bin is reached and left by a joint-space move.
BIN_DROP_POSITION = (0.0, -0.45, 0.55)
WORKSPACE = (np.array([-0.35, -0.75, 0.05]), np.array([1.05, 0.75, 1.15]))


def _options(cls: type, given: dict[str, Any], what: str) -> dict[str, Any]:
    names = {f.name for f in fields(cls)}
    unknown = set(given) - names
    if unknown:
        raise ValueError(f"sim profile: unknown {what} option(s) {sorted(unknown)} (allowed: {sorted(names)})")
    return dict(given)


def select_layout(config: dict[str, Any], seed: int | None):
    """The profile's preset (or its ``layout_variant``), or a layout generated from ``seed`` when the
    profile names none."""
    name = config.get("layout")
    params = config.get("layout_params") or {}
    if name is None:
        if config.get("layout_variant", 0) not in (0, None):
            raise ValueError(f"sim profile: layout_variant {config['layout_variant']!r} needs a preset layout "
                             f"(layout: one of {', '.join(list_layouts())}); without one the layout is "
                             "generated from the seed")
        return generate_layout(0 if seed is None else seed, **_generator_params(params))
    if params:
        raise ValueError(f"sim profile: layout_params {params!r} is for generated layouts; layout {name!r} is a "
                         "preset (set layout: null to generate one from the run seed)")
    if name not in list_layouts():
        raise ValueError(f"sim profile: unknown layout {name!r} (presets: {', '.join(list_layouts())})")
    variant = config.get("layout_variant", 0)
    if isinstance(variant, bool) or not isinstance(variant, int) or variant < 0:
        raise ValueError(f"sim profile: layout_variant must be an integer ≥ 0, got {variant!r}")
    return preset_variant(name, variant)


def _generator_params(params: Any) -> dict[str, Any]:
    """``layout_params`` checked against the generator's arguments (one-line errors naming the value)."""
    if not isinstance(params, dict):
        raise ValueError(f"sim profile: layout_params must be a mapping of generator arguments, got {params!r}")
    unknown = set(params) - set(GENERATOR_PARAMS)
    if unknown:
        raise ValueError(f"sim profile: unknown layout_params {sorted(unknown)} (allowed: {', '.join(GENERATOR_PARAMS)})")
    checked = {}
    for key, given in params.items():
        kind = GENERATOR_PARAMS[key]
        if given is None and key == "front_leaves":
            checked[key] = None
            continue
        if isinstance(given, bool) or not isinstance(given, (int, float)) or (kind is int and given != int(given)):
            raise ValueError(f"sim profile: layout_params {key} must be {'an integer' if kind is int else 'a number'}, "
                             f"got {given!r}")
        checked[key] = kind(given)
    return checked


def bin_configuration(kinematics: ArmKinematics, position) -> np.ndarray:
    """Joints putting the TCP at ``position`` over the bin, in the home posture turned to face −y."""
    return turned_configuration(kinematics, np.array(home_q(), float), position, -np.pi / 2,
                                what="sim profile: bin_position")


def build(config: dict[str, Any], seed: int | None = None, *, control_rate: float = EXECUTION.control_rate,
          policy: Policy | None = None) -> Drivers:
    """The MuJoCo canopy with the sim arm, gripper, camera, ground-truth detector and referee.

    ``control_rate`` is the tree's (Hz); ``policy``, when given, drives the arm instead of the one
    the config's ``policy`` names (a checkpoint loaded once for many runs)."""
    require(config, CONFIG_SPEC, "sim profile")
    noise_seed = 0 if seed is None else int(seed)
    camera_config = CameraConfig(**_options(CameraConfig, dict(config.get("camera", {}), seed=noise_seed), "camera"))
    layout = select_layout(config, seed)
    appearance = effects = dressing = None
    if config.get("appearance") is not None and config.get("randomisation") is not None:
        raise ValueError("sim profile: give appearance or randomisation, not both")
    if config.get("appearance") is not None:
        appearance, effects = appearance_from_config(config["appearance"], layout, noise_seed)
        layout = randomised_layout(layout, appearance)
    if config.get("randomisation") is not None:
        scene = scene_from_config(config["randomisation"], layout, noise_seed)
        appearance, layout, dressing = scene.appearance, scene.layout, scene.dressing
    world = SimWorld(layout, timestep=float(config.get("timestep", 1.0 / 480.0)),
                     camera=camera_config, seed=noise_seed, appearance=appearance, dressing=dressing)
    arm = SimArm(world, servo_rate=float(config.get("servo_rate", 120.0)))
    gripper = SimGripper(world)
    renderer = SimRenderer(world, camera_config, image_effects=effects)
    camera = SimCamera(renderer, lost_frame_rate=float(config.get("lost_frame_rate", 0.0)), seed=noise_seed + 1)
    detector = make_sim_detector(config.get("detector"), world, camera, noise_seed + 2)
    description = load_arm()
    kinematics = description.kinematics
    motion = CartesianExecutor(kinematics, arm, gripper, description.limits,
                               named_poses={}, named_configurations={
                                   "home": np.asarray(home_q()),
                                   "bin": bin_configuration(kinematics, config.get("bin_position", BIN_DROP_POSITION))},
                               workspace=WORKSPACE, **{"control_rate": control_rate, **config.get("motion", {})})
    if policy is None:
        policy = make_policy(dict(config.get("policy", {"type": "demonstrator"})), motion.control_rate,
                             noise_seed + 3, demonstrator=config.get("demonstrator"))
    referee = SimReferee(world, gripper)
    motion.step_observers.append(referee.observe)
    return Drivers(clock=SimClock(world), camera=camera, arm=arm, gripper=gripper, detector=detector,
                   policy=policy, motion=motion, referee=referee, extras={"world": world, "renderer": renderer})
