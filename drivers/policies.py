"""The policy of a profile from its ``policy`` config: the scripted demonstrator or a LeRobot checkpoint.

One factory for every backend and for the callers that make a policy themselves (the evaluation
loads a checkpoint once for all its episodes): ``{type: demonstrator, ...options}`` is
:class:`~harvest_bt.drivers.demonstrator.ScriptedDemonstrator` (options from the profile's
``demonstrator`` entry, then the policy config's own), ``{type: act, checkpoint: PATH | shipped:NAME}``
is :class:`~harvest_bt.policy.lerobot.LeRobotPolicy` (``device``: where it runs, ``auto`` by default). The control rate is the tree's
(``control_rate``, docs/design.md §4): the demonstrator's speeds are per control period.
"""

from __future__ import annotations

from typing import Any

from harvest_bt.config_schema import Section, Variants, value
from harvest_bt.devices import resolve_device
from harvest_bt.interfaces import Policy

from .demonstrator import ScriptedDemonstrator

POLICY_TYPES = ("demonstrator", "act")

#: :class:`~harvest_bt.drivers.demonstrator.ScriptedDemonstrator`'s options (a profile's ``demonstrator`` entry)
DEMONSTRATOR_OPTIONS = Section({
    "chunk_size": value(int, 1), "speed": value(float, 0.0, description="m/s"),
    "rot_speed": value(float, 0.0, description="rad/s"), "final_speed": value(float, 0.0, description="m/s"),
    "slow_zone": value(float, 0.0, description="m"), "standoff": value(float, 0.0, description="m"),
    "grasp_depth": value(float, description="m past the harvest point"),
    "align_tolerance": value(float, 0.0, description="m"), "close_tolerance": value(float, 0.0, description="m"),
    "noise": value(float, 0.0, description="m per action"), "turn_zone": value(float, 0.0, description="m"),
    "part_at": value(float, 0.0, description="m before the harvest point"), "part_opening": value(float, 0.0, 1.0),
    "grip_rate": value(float, 0.0, description="gripper opening per second"),
    "seed": value(int, 0),
})
#: a profile's ``policy`` entry
POLICY_SPEC = Variants({"demonstrator": DEMONSTRATOR_OPTIONS,
                        "act": Section({"checkpoint": value(str, description="a LeRobot checkpoint or shipped:NAME"),
                                        "device": value(str, description="auto (default), cpu, cuda, cuda:N, mps")})},
                       default="demonstrator")


def make_policy(policy_config: dict[str, Any], control_rate: float, seed: int,
                demonstrator: dict[str, Any] | None = None) -> Policy:
    """The policy ``policy_config`` names (see the module doc); a one-line ValueError for a bad one."""
    config = dict(policy_config)
    kind = config.pop("type", "demonstrator")
    if kind == "demonstrator":
        return ScriptedDemonstrator(control_rate=control_rate, seed=seed, **{**(demonstrator or {}), **config})
    if kind == "act":
        from harvest_bt.policy.lerobot import LeRobotPolicy

        if "checkpoint" not in config:
            raise ValueError("policy type 'act' needs a 'checkpoint' path")
        return LeRobotPolicy.from_checkpoint(config["checkpoint"], device=resolve_device(config.get("device")))
    raise ValueError(f"unknown policy type {kind!r} (available: {', '.join(POLICY_TYPES)})")
