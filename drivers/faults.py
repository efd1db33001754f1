"""Faults injected into the sim's drivers, to measure what a tree does about them
(``benchmarks/faults.py``, docs/design.md §6) and to test a tree of your own against them.

``backend: harvest_bt.drivers.faults:build`` takes the sim profile's config plus a ``faults``
mapping (each entry off when absent):

- ``policy_nan``: the policy returns a NaN chunk at the second query of every attempt (the attempt
  starts when Schedule tells the referee, so the policy wrapper learns of it there);
- ``arm_raises_at``: the arm adapter raises at its N-th joint command (once), as a real adapter does
  when its connection drops mid-motion;
- ``camera_stops_after``: the camera delivers N frames, then none (unplugged);
- ``process_exits_at`` with ``exit_marker`` (a file): the whole process ends (``os._exit``) at the
  arm's N-th joint command, unless the marker exists, which it writes first: a worker killed
  mid-episode once (``eval --workers``), whose episode then runs through on another worker.

The sensor faults the sim has already (``lost_frame_rate``, the ground-truth detector's
``dropout``, the camera's ``edge_holes``) are ordinary sim config entries.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from harvest_bt.config_schema import Section, require, value
from harvest_bt.interfaces import Drivers, Policy
from harvest_bt.method.params import EXECUTION

from .sim import profile as sim_profile

FAULTS = Section({
    "policy_nan": value(bool, description="a NaN chunk at the second query of every attempt"),
    "arm_raises_at": value(int, 1, description="the joint command at which the arm adapter raises (once)"),
    "camera_stops_after": value(int, 0, description="frames delivered before the camera stops"),
    "process_exits_at": value(int, 1, description="the joint command at which the process exits (once per marker)"),
    "exit_marker": value(str, description="the file that says the process has exited once already"),
})
#: the sim profile's config plus ``faults``
CONFIG_SPEC = Section({**sim_profile.CONFIG_SPEC.fields, "faults": FAULTS})


class NaNOncePerAttempt:
    """A policy whose second query of each attempt returns NaN (the rest is the wrapped policy's)."""

    def __init__(self, inner: Policy) -> None:
        self.inner, self.name = inner, f"{inner.name} + NaN once per attempt"
        self.uses_masks = getattr(inner, "uses_masks", False)
        self.queries = 0

    def begin_attempt(self) -> None:
        self.queries = 0

    def reset(self) -> None:
        self.inner.reset()

    def predict(self, rgb: np.ndarray, x_t: np.ndarray, e_t: np.ndarray, **kwargs: Any) -> np.ndarray:
        self.queries += 1
        chunk = self.inner.predict(rgb, x_t, e_t, **kwargs)
        return np.full_like(np.asarray(chunk, float), np.nan) if self.queries == 2 else chunk


class AttemptSignal:
    """The referee, also telling ``listener`` when an attempt begins."""

    def __init__(self, inner: Any, listener: NaNOncePerAttempt) -> None:
        self.inner, self.listener = inner, listener

    def begin_attempt(self, source_id: Any, P_selected: Any = None) -> None:
        self.listener.begin_attempt()
        self.inner.begin_attempt(source_id, P_selected)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


class ArmThatRaises:
    """An arm adapter that raises at its ``at``-th joint command, once (a dropped connection)."""

    def __init__(self, inner: Any, at: int) -> None:
        self.inner, self.at, self.commands = inner, int(at), 0

    def command_joint_positions(self, q: np.ndarray) -> None:
        self.commands += 1
        if self.commands == self.at:
            raise ConnectionError(f"arm adapter: connection lost at joint command {self.at}")
        self.inner.command_joint_positions(q)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


class ArmThatEndsItsProcess:
    """An arm adapter whose process exits at its ``at``-th joint command, unless ``marker`` exists
    (written just before: the process dies once)."""

    def __init__(self, inner: Any, at: int, marker: str) -> None:
        self.inner, self.at, self.marker, self.commands = inner, int(at), Path(marker), 0

    def command_joint_positions(self, q: np.ndarray) -> None:
        self.commands += 1
        if self.commands == self.at and not self.marker.exists():
            self.marker.write_text(f"process {os.getpid()} exited at joint command {self.at}\n")
            os._exit(70)
        self.inner.command_joint_positions(q)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


class CameraThatStops:
    """A camera that delivers ``after`` frames, then none."""

    def __init__(self, inner: Any, after: int) -> None:
        self.inner, self.after, self.captures = inner, int(after), 0

    def capture(self) -> Any:
        self.captures += 1
        return self.inner.capture() if self.captures <= self.after else None

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def inject(drivers: Drivers, faults: dict[str, Any]) -> Drivers:
    """``drivers`` with the ``faults`` (see the module doc) wrapped around their parts."""
    if faults.get("policy_nan"):
        drivers.policy = NaNOncePerAttempt(drivers.policy)
        drivers.referee = AttemptSignal(drivers.referee, drivers.policy)
    if faults.get("arm_raises_at") is not None:
        drivers.arm = ArmThatRaises(drivers.arm, faults["arm_raises_at"])
        drivers.motion.arm = drivers.arm
    if faults.get("process_exits_at") is not None:
        if not faults.get("exit_marker"):
            raise ValueError("faults profile: process_exits_at needs exit_marker (a file path)")
        drivers.arm = ArmThatEndsItsProcess(drivers.arm, faults["process_exits_at"], faults["exit_marker"])
        drivers.motion.arm = drivers.arm
    if faults.get("camera_stops_after") is not None:
        drivers.camera = CameraThatStops(drivers.camera, faults["camera_stops_after"])
    return drivers


def build(config: dict[str, Any], seed: int | None = None, *, control_rate: float = EXECUTION.control_rate,
          policy: Policy | None = None) -> Drivers:
    """The sim's drivers (:func:`harvest_bt.drivers.sim.profile.build`) with ``config["faults"]``."""
    require(config, CONFIG_SPEC, "faults profile")
    sim_config = {k: v for k, v in config.items() if k != "faults"}
    drivers = sim_profile.build(sim_config, seed, control_rate=control_rate, policy=policy)
    return inject(drivers, dict(config.get("faults") or {}))
