"""Motion leaves: ExecuteChunk (receding horizon, first k actions), Retract, BackOff, MoveToBin, MoveHome,
Release.

Every motion leaf stops the arm when it is halted while RUNNING (timeout, abort, a fault elsewhere).
"""

from __future__ import annotations

import numpy as np

from harvest_bt import blackboard as bbk
from harvest_bt.method.params import EXECUTION
from harvest_bt.tree.registry import register_leaf
from harvest_bt.tree.spec import HarvestBehaviour, ParamInfo

from .common import Status, fail


class _MotionLeaf(HarvestBehaviour):
    """Stops the arm when halted mid-motion."""

    DRIVERS = ("motion",)

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self.status == Status.RUNNING and self.drivers is not None:
            self.drivers.motion.stop()
            self.feedback_message = "halted: arm stopped"


@register_leaf()
class ExecuteChunk(_MotionLeaf):
    """Execute the first ``k`` actions of the chunk, one per tick (one control period at f Hz)."""

    PARAMS = {"k": ParamInfo(int, required=False, default_value=EXECUTION.k, minimum=1,
                             description="actions executed per query (receding horizon)")}
    READS = bbk.ports(bbk.CHUNK)
    WRITES = bbk.ports(bbk.FAILURE_REASON)

    def initialise(self) -> None:
        chunk = self.read(bbk.CHUNK)
        self.actions = np.asarray(chunk)[: self.params["k"]] if chunk is not None else np.zeros((0, 7))
        self.index = 0

    def update(self) -> Status:
        if self.index >= len(self.actions):
            return Status.SUCCESS if len(self.actions) else fail(self, "no chunk to execute")
        result = self.drivers.motion.execute_action(self.actions[self.index])
        self.index += 1
        if result.failed:
            self.drivers.motion.stop()
            return fail(self, result.reason)
        self.feedback_message = f"action {self.index}/{len(self.actions)}"
        return Status.SUCCESS if self.index >= len(self.actions) else Status.RUNNING


Waypoint = tuple[np.ndarray, str]


class _MoveLeaf(_MotionLeaf):
    """Runs through a list of waypoints (pose, path), one move at a time, one control period per tick;
    path "line" is a straight line, "joint" a joint-space move (see the Motion interface). A waypoint
    may be a list of alternatives, best first: the first one the motion driver can plan is taken."""

    WRITES = bbk.ports(bbk.FAILURE_REASON)

    def waypoints(self) -> list[Waypoint | list[Waypoint]]:
        raise NotImplementedError

    def initialise(self) -> None:
        self.pending = self.waypoints()
        self.started = False

    def _start(self, waypoint: Waypoint | list[Waypoint]):
        for option in waypoint if isinstance(waypoint, list) else [waypoint]:
            result = self.drivers.motion.start_move(*option)
            if not result.failed:
                break
        return result

    def update(self) -> Status:
        while self.pending:
            if not self.started:
                result = self._start(self.pending[0])
                self.started = True
            else:
                result = self.drivers.motion.step()
            if result.failed:
                self.drivers.motion.stop()
                return fail(self, f"{self.name}: {result.reason}")
            if not result.done:
                return Status.RUNNING
            self.pending.pop(0)
            self.started = False
            if self.pending:
                return Status.RUNNING
        return Status.SUCCESS


def _along_tool_axis(T: np.ndarray, distance: float) -> np.ndarray:
    """``T`` moved by ``distance`` along its own z axis (the approach direction), in the base frame."""
    out = T.copy()
    out[:3, 3] = T[:3, 3] + distance * T[:3, 2]
    return out


def _radial(p: np.ndarray) -> float:
    return float(np.hypot(p[0], p[1]))


@register_leaf()
class Retract(_MoveLeaf):
    """Pull back along the approach axis (this detaches a held fruit), then go to the observation pose.

    The pull-back stops at the home pose's distance from the base (an arm already at or behind the
    observation pose only goes home) and is shortened (¾, ½, ¼) where the arm cannot make all of it."""

    PARAMS = {
        "distance": ParamInfo(float, required=False, default_value=0.12, minimum=0.0, maximum=0.5,
                              description="pull-back along the tool axis before going home (m)"),
        "to_home": ParamInfo(bool, required=False, default_value=True, description="finish at the home pose"),
    }

    def waypoints(self) -> list[Waypoint | list[Waypoint]]:
        motion = self.drivers.motion
        T, home = motion.ee_pose(), motion.named_pose("home")
        along = T[:3, 2]
        # how far back the tool axis may go before the TCP is nearer the base than home
        room = (_radial(T[:3, 3]) - _radial(home[:3, 3])) / max(float(np.hypot(along[0], along[1])), 1e-6)
        pull = min(self.params["distance"], max(room, 0.0))
        points: list = [[(_along_tool_axis(T, -pull * f), "line") for f in (1.0, 0.75, 0.5, 0.25)]] if pull > 1e-3 else []
        if self.params["to_home"]:
            points.append((home, "joint"))
        return points


@register_leaf()
class BackOff(_MoveLeaf):
    """Back off along the approach axis to widen the view before a rescan."""

    PARAMS = {"distance": ParamInfo(float, required=False, default_value=0.08, minimum=0.0, maximum=0.5,
                                    description="back-off along the tool axis (m)")}

    def waypoints(self) -> list[Waypoint | list[Waypoint]]:
        return [(_along_tool_axis(self.drivers.motion.ee_pose(), -self.params["distance"]), "line")]


@register_leaf()
class MoveToBin(_MoveLeaf):
    """Carry the fruit to the drop pose above the collection bin."""

    def waypoints(self) -> list[Waypoint | list[Waypoint]]:
        return [(self.drivers.motion.named_pose("bin"), "joint")]


@register_leaf()
class MoveHome(_MoveLeaf):
    """Go to the observation (home) pose, from which each attempt scans the canopy."""

    def waypoints(self) -> list[Waypoint | list[Waypoint]]:
        return [(self.drivers.motion.named_pose("home"), "joint")]


@register_leaf()
class Release(HarvestBehaviour):
    """Open the gripper over the bin, holding the arm still; SUCCESS once it is open, holds nothing, and
    the fruit has had ``settle_ticks`` control periods to drop."""

    PARAMS = {"max_ticks": ParamInfo(int, required=False, default_value=24, minimum=1,
                                     description="control periods to wait for the gripper to open"),
              "settle_ticks": ParamInfo(int, required=False, default_value=8, minimum=0,
                                        description="control periods to wait after opening, for the fruit to fall")}
    WRITES = bbk.ports(bbk.FAILURE_REASON)
    DRIVERS = ("gripper", "motion")

    def initialise(self) -> None:
        self.drivers.gripper.set_opening(1.0)
        self.waited = 0
        self.settled = 0

    def update(self) -> Status:
        gripper = self.drivers.gripper
        if gripper.opening() >= 0.9 and not gripper.is_holding():
            if self.settled >= self.params["settle_ticks"]:
                return Status.SUCCESS
            self.settled += 1
        result = self.drivers.motion.hold()
        if result.failed:
            return fail(self, f"Release: {result.reason}")
        self.waited += 1
        if self.waited >= self.params["max_ticks"]:
            return fail(self, "gripper did not open")
        return Status.RUNNING
