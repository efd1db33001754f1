"""Driver interfaces (docs/design.md §6): what leaves and the runner may ask of the hardware or the simulator.

The one place the driver contracts live: the protocols of each slot (:class:`Camera`, :class:`Arm`,
:class:`Gripper`, :class:`Detector`, :class:`Policy`, :class:`Motion`, :class:`Referee`) and the
:class:`Drivers` bundle a profile's backend returns. Leaves depend on these protocols only; concrete
backends (sim, mock, RealSense, the LeRobot policy) are chosen by a driver profile and injected at
``setup(drivers=...)``. All poses are 4×4 homogeneous transforms in the base frame B, SI units
(docs/design.md §3).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any, Protocol, runtime_checkable

import numpy as np

from harvest_bt.types import Detection, RGBDFrame


class Clock(Protocol):
    """The time base of a run: simulated seconds in the sim and mocks, wall time on a robot."""

    def now(self) -> float: ...


class FrameError(ValueError):
    """A frame a driver cannot use (an image of the wrong shape or dtype, depth that does not fit
    it). The Detect leaf fails with it as with a lost frame, so the tree's recovery takes over."""


@runtime_checkable
class Camera(Protocol):
    """An RGB-D camera; ``capture`` returns None when a frame is lost."""

    def capture(self) -> RGBDFrame | None: ...

    def stop(self) -> None: ...


@runtime_checkable
class Arm(Protocol):
    """Joint-level arm: the adapter interface a real arm implements to run harvest-bt trees.

    Kinematics never come from the arm: they come from the same URDF through Pinocchio, so an
    adapter only moves joints. The sim arm is the first implementation.

    - ``joint_names``: the arm joints in URDF order (the gripper is a separate driver).
    - ``servo_rate``: Hz at which joint-position setpoints are streamed (e.g. 120, 500).
    - ``joint_positions()`` / ``joint_velocities()``: measured state, rad and rad/s.
    - ``command_joint_positions(q)``: take ``q`` as the setpoint for one servo period and return when
      that period is over (a real adapter paces to its controller's clock; the sim steps physics).
      Setpoints arrive already smoothed (Ruckig, jerk-limited) and within the URDF limits.
    - ``stop()``: hold the current position; called on every fault and halt.
    """

    joint_names: list[str]
    servo_rate: float

    def joint_positions(self) -> np.ndarray: ...

    def joint_velocities(self) -> np.ndarray: ...

    def command_joint_positions(self, q: np.ndarray) -> None: ...

    def stop(self) -> None: ...


@runtime_checkable
class Gripper(Protocol):
    """A parallel gripper; opening 0 = closed … 1 = open."""

    def set_opening(self, g: float) -> None: ...

    def opening(self) -> float: ...

    def is_holding(self) -> bool: ...

    def stop(self) -> None: ...


@runtime_checkable
class Detector(Protocol):
    """Instance segmentation with a harvest-point keypoint: eq. (4)'s {(M_i, u_i, c_i)}; a frame it
    cannot use raises :class:`FrameError`."""

    def detect(self, frame: RGBDFrame) -> list[Detection]: ...


@runtime_checkable
class Policy(Protocol):
    """A chunking policy: (RGB, x_t (7), e_t (8)) → H×7 actions (docs/design.md §3).

    A policy that also looks at the fruit masks (the ACT + masks baseline) says so with a true
    ``uses_masks`` attribute; QueryPolicy then calls ``predict(rgb, x_t, e_t, masks=IMAGE)`` with the
    union of the current frame's detected masks as a uint8 H×W×3 image (255 on a fruit,
    ``harvest_bt.policy.features.mask_image``). Policies without the attribute never get ``masks``.
    """

    name: str

    def reset(self) -> None: ...

    def predict(self, rgb: np.ndarray, x_t: np.ndarray, e_t: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class MotionStatus:
    """Outcome of one motion step: ``state`` is "running", "done" or "failed" (with a reason)."""

    state: str
    reason: str = ""

    @property
    def failed(self) -> bool:
        return self.state == "failed"

    @property
    def done(self) -> bool:
        return self.state == "done"


RUNNING = MotionStatus("running")
DONE = MotionStatus("done")


@runtime_checkable
class Motion(Protocol):
    """End-effector motion: ACT actions and point-to-point moves through IK (+ smoothing) to the arm.

    ``reachable`` says, without moving, whether the arm has a joint solution for a TCP pose (the
    scheduler drops a candidate it cannot reach).
    ``execute_action`` applies one action of a chunk over one control period (1/f s): target pose =
    current pose ⊕ action (docs/design.md §3), gripper set to the action's opening. ``start_move``/``step``
    run a move to a pose over several control periods, along a straight line (``path="line"``:
    retract, back off) or in joint space (``path="joint"``: home, the bin). ``hold`` keeps the arm where it is for one
    control period (time passes: the gripper can open, a fruit can fall). ``stop`` brings the arm
    to rest. ``step_observers`` are called after every control period (the referee, the trace
    recorder).
    """

    control_rate: float
    step_observers: list[Callable[[], None]]

    def ee_pose(self) -> np.ndarray: ...

    def camera_pose(self) -> np.ndarray: ...

    def named_pose(self, name: str) -> np.ndarray: ...

    def reachable(self, pose: np.ndarray) -> bool: ...

    def execute_action(self, action: np.ndarray) -> MotionStatus: ...

    def start_move(self, goal: np.ndarray, path: str = "line") -> MotionStatus: ...

    def step(self) -> MotionStatus: ...

    def hold(self) -> MotionStatus: ...

    def stop(self) -> None: ...


@runtime_checkable
class Referee(Protocol):
    """Ground-truth scoring of attempts (sim and mocks only; absent on a real robot).

    ``begin_attempt`` is told the scheduled fruit's ground-truth id; ``judge`` returns
    ``{"success": bool, "approach": bool, "reason": str | None, ...}`` by the paper's definitions;
    ``fruits_left`` lists the fruits still on the tree (an episode ends when none is a candidate,
    which need not mean none is left).
    """

    def begin_attempt(self, source_id: int | None, P_selected: np.ndarray | None = None) -> None:
        """The attempt on the scheduled fruit starts: ``source_id`` when the detector knows it,
        else the referee finds the fruit at the selected harvest point ``P_selected`` (B)."""

    def judge(self, tree_outcome: str, tree_reason: str | None) -> dict: ...

    def fruits_left(self) -> list[int]: ...

    def observe(self) -> None: ...


log = logging.getLogger("harvest_bt")


@dataclass
class Drivers:
    """The backends a profile selected; leaves reach them through ``setup(drivers=...)``.

    ``referee`` is the ground truth of the sim and the mocks (None on a robot). ``extras`` holds
    backend objects no leaf uses (the sim world, for tools that inspect it). :meth:`stop_all` is the
    safe state after a fault; :meth:`close` releases what the backends hold (renderers, devices)
    once a run is over.
    """

    clock: Clock
    camera: Camera | None = None
    arm: Arm | None = None
    gripper: Gripper | None = None
    detector: Detector | None = None
    policy: Policy | None = None
    motion: Motion | None = None
    referee: Referee | None = None
    extras: dict[str, Any] = field(default_factory=dict)

    STOP_ORDER = ("motion", "arm", "gripper", "camera")
    CLOSE_ORDER = ("detector", "camera", "gripper", "arm")  # the policy belongs to whoever made it

    def stop_all(self) -> list[str]:
        """Stop motion first, then the arm, gripper and camera; returns the problems met (logged)."""
        return self._call_each(self.STOP_ORDER, "stop")

    def close(self) -> list[str]:
        """Release every driver that holds something (``close()`` where a driver has one), each once
        even when several slots share it; returns the problems met (logged), never raises."""
        return self._call_each(self.CLOSE_ORDER, "close")

    def _call_each(self, slots: tuple[str, ...], method: str) -> list[str]:
        problems, done = [], set()
        for name in slots:
            driver = getattr(self, name)
            call = getattr(driver, method, None)
            if call is None or id(driver) in done:
                continue
            done.add(id(driver))
            try:
                call()
            except Exception as exc:  # a failing stop/close must not prevent the others
                problems.append(f"{name}.{method}() failed: {exc}")
                log.error("%s.%s() failed: %s", name, method, exc)
        return problems

    def describe(self) -> dict[str, str]:
        """Backend class per driver slot, for run summaries."""
        return {f.name: type(getattr(self, f.name)).__name__ for f in fields(self)
                if f.name != "extras" and getattr(self, f.name) is not None}
