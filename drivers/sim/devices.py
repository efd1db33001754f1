"""The sim backends behind the driver interfaces, on one :class:`~.world.SimWorld`.

Time is the world's simulated time: the arm advances physics when it is commanded (one servo
period per setpoint, as a real controller would run), so nothing sleeps and a run goes as fast as
the CPU allows. The detector is ground truth from the renderer, with optional pixel and confidence
noise and seeded dropout, so the persistence steps are exercised as a learned detector would.
"""

from __future__ import annotations

import logging

import numpy as np

from harvest_bt.method.approach import approach_frame, grasp_orientation
from harvest_bt.method.transforms import matrix_to_rotvec
from harvest_bt.types import Detection, RGBDFrame

from .groundtruth import annotated_harvest_point, ground_truth
from .render import RenderOutput, SimRenderer
from .world import SimWorld

log = logging.getLogger("harvest_bt.sim")


class SimClock:
    """The world's simulated time."""

    def __init__(self, world: SimWorld) -> None:
        self.world = world

    def now(self) -> float:
        return self.world.time


class SimArm:
    """The arm adapter of the sim (the first implementation of the :class:`Arm` interface).

    Each setpoint is held for one servo period (``servo_rate``), with the joint velocity implied by
    consecutive setpoints as the servo's feed-forward, while physics steps.
    """

    def __init__(self, world: SimWorld, servo_rate: float = 120.0) -> None:
        self.world, self.servo_rate = world, float(servo_rate)
        self.joint_names = list(world.arm_joint_names)
        self.substeps = max(1, int(round(1.0 / (self.servo_rate * world.timestep))))
        if abs(self.substeps * world.timestep * self.servo_rate - 1.0) > 1e-6:
            raise ValueError(f"servo_rate {servo_rate} Hz is not a whole number of physics steps of "
                             f"{world.timestep} s")
        self._last: np.ndarray | None = None
        self.stopped = False

    def joint_positions(self) -> np.ndarray:
        return self.world.arm_q()

    def joint_velocities(self) -> np.ndarray:
        return self.world.arm_qd()

    def command_joint_positions(self, q: np.ndarray) -> None:
        q = np.asarray(q, float)
        qd = None if self._last is None else (q - self._last) * self.servo_rate
        self.world.set_arm_targets(q, qd)
        self._last = q.copy()
        self.world.step(self.substeps)
        self.stopped = False

    def stop(self) -> None:
        """Hold the current position."""
        q = self.world.arm_q()
        self.world.set_arm_targets(q, np.zeros_like(q))
        self._last = q
        self.stopped = True


class SimGripper:
    """The gripper; it holds a fruit when both finger pads touch it and the fingers are not shut."""

    def __init__(self, world: SimWorld, min_hold_opening: float = 0.05) -> None:
        self.world, self.min_hold_opening = world, min_hold_opening

    def set_opening(self, g: float) -> None:
        self.world.set_gripper_opening(g)

    def opening(self) -> float:
        return self.world.gripper_opening()

    def held_fruit(self) -> int | None:
        """The fruit between the fingers, if any."""
        if self.world.gripper_opening() < self.min_hold_opening:
            return None
        return self.world.fruit_in_gripper()

    def is_holding(self) -> bool:
        return self.held_fruit() is not None

    def stop(self) -> None:
        """Keep the current grip: a stop never drops a fruit."""


class SimCamera:
    """The wrist RGB-D camera; ``lost_frame_rate`` drops whole frames (seeded) as a USB camera can."""

    def __init__(self, renderer: SimRenderer, lost_frame_rate: float = 0.0, seed: int = 0) -> None:
        self.renderer, self.lost_frame_rate = renderer, lost_frame_rate
        self.rng = np.random.default_rng(seed)
        self.last: RenderOutput | None = None

    def capture(self) -> RGBDFrame | None:
        if self.lost_frame_rate > 0 and self.rng.random() < self.lost_frame_rate:
            return None
        self.last = self.renderer.render()
        return self.last.to_frame()

    def stop(self) -> None:
        """Nothing to stop between frames (a halt leaves the renderer ready for the next run)."""

    def close(self) -> None:
        """Release the renderer's GL context (``Drivers.close`` at the end of a run)."""
        self.renderer.close()


class SimGroundTruthDetector:
    """Instance masks and annotated harvest points from the renderer, degraded like a detector.

    ``pixel_noise``: std (px) added to each harvest point; ``confidence``: score of a fully visible
    fruit, scaled down with occlusion (``confidence · (0.5 + 0.5·visible fraction)``) plus
    ``confidence_noise``; ``dropout``: probability that a fruit is missed in a frame; fruits with
    fewer than ``min_pixels`` visible pixels are not detected.
    """

    def __init__(self, world: SimWorld, camera: SimCamera, pixel_noise: float = 1.0, confidence: float = 0.95,
                 confidence_noise: float = 0.02, dropout: float = 0.05, min_pixels: int = 150, seed: int = 0) -> None:
        self.world, self.camera = world, camera
        self.pixel_noise, self.confidence, self.confidence_noise = pixel_noise, confidence, confidence_noise
        self.dropout, self.min_pixels = dropout, min_pixels
        self.rng = np.random.default_rng(seed)

    def detect(self, frame: RGBDFrame) -> list[Detection]:
        rendered = self.camera.last
        if rendered is None or rendered.stamp != frame.stamp:
            raise RuntimeError("the ground-truth detector needs the frame the sim camera rendered last")
        detections = []
        for truth in ground_truth(self.world, rendered, min_pixels=self.min_pixels, use_sensor_depth=True):
            if self.dropout > 0 and self.rng.random() < self.dropout:
                continue
            u = np.asarray(truth.harvest_point_px, float) + self.rng.normal(0.0, self.pixel_noise, 2)
            c = self.confidence * (0.5 + 0.5 * truth.visible_fraction) + self.rng.normal(0.0, self.confidence_noise)
            detections.append(Detection(mask=truth.visible_mask, u=u, confidence=float(np.clip(c, 0.0, 1.0)),
                                        source_id=truth.fruit_id))
        return detections


#: how far a selected harvest point may lie from a fruit's surface for the referee to call it that fruit (m)
IDENTIFY_DISTANCE = 0.03


class SimReferee:
    """Scores an attempt from the world's ground truth by the paper's definitions (Section IV-B).

    Success: the scheduled fruit went into the bin during the attempt. Approach success: the TCP came
    within ``approach_distance`` of its surface. Failure reasons, most specific first: wrong fruit
    (another fruit was taken; also an approach failure, as the paper counts it), knocked off (the
    target left its magnet without being between the fingers), dropped (the fingers held the target
    but it did not reach the bin: it slipped out on the way), closed early/empty (the gripper shut
    on nothing), else the tree's reason (target lost, IK failure, budget exceeded…).

    A knocked-off target also gets ``knock_off``: where the hand was at the last control period the
    fruit still hung (:meth:`hand_at_target`), and when, so a failure says whether the hand came
    in off the line, turned, or closed too early.
    """

    def __init__(self, world: SimWorld, gripper: SimGripper, approach_distance: float = 0.02) -> None:
        self.world, self.gripper, self.approach_distance = world, gripper, approach_distance
        self.target: int | None = None
        self.min_distance = np.inf
        self.knocked: set[int] = set()
        self.grasped: set[int] = set()
        self.closed_empty = False
        self._attached: set[int] = set(world.fruits_attached())
        self._binned_before: set[int] = set()
        self._t_begin = world.time
        self._hand_before: dict | None = None
        self.knock_off: dict | None = None

    def begin_attempt(self, source_id: int | None, P_selected: np.ndarray | None = None) -> None:
        """Start scoring an attempt on ``source_id``; a learned detector knows no ids, so then the
        target is the fruit on the tree whose body is nearest ``P_selected`` (within
        :data:`IDENTIFY_DISTANCE` of its surface; none: the scheduled "fruit" was not one)."""
        if source_id is None and P_selected is not None:
            source_id = self.fruit_at(P_selected)
        self.target = source_id
        self.min_distance = np.inf
        self.knocked, self.grasped, self.closed_empty = set(), set(), False
        self._attached = set(self.world.fruits_attached())
        self._binned_before = set(self.world.fruits_in_bin())
        self._t_begin = self.world.time
        self._hand_before, self.knock_off = None, None

    def fruit_at(self, P: np.ndarray) -> int | None:
        """The attached fruit whose surface is nearest ``P`` (B), if within :data:`IDENTIFY_DISTANCE`."""
        w = self.world
        best, best_d = None, IDENTIFY_DISTANCE
        for fid in w.fruits_attached():
            d = abs(float(np.linalg.norm(np.asarray(P, float) - w.fruit_centre(fid))) - w.fruit_radius(fid))
            if d <= best_d:
                best, best_d = fid, d
        return best

    def hand_at_target(self) -> dict:
        """The hand against the target's true harvest point P, in the approach frame at P:
        ``tcp_offset_m`` = (along the approach axis, sideways z × axis, up) of the TCP − P (a centred
        grasp: about (grasp depth, 0, 0)); ``orientation_error_deg``, the angle from the grasp
        orientation (tool z on the axis, fingers opening horizontally); ``tool_axis_deg``, the tool
        z axis's angle to the approach axis alone; ``gripper_opening`` (1 open, 0 closed)."""
        w, i = self.world, self.target
        P = annotated_harvest_point(w.fruit_centre(i), w.fruit_radius(i), w.fruit_stem_anchor(i),
                                    body=w.fruit_body_axes(i))
        F = approach_frame(P)
        T = w.tcp_pose()
        R = T[:3, :3]
        tilt = float(np.degrees(np.arccos(np.clip(R[:, 2] @ F[0], -1.0, 1.0))))
        turn = float(np.degrees(np.linalg.norm(matrix_to_rotvec(grasp_orientation(F[0]).T @ R))))
        return {"tcp_offset_m": (F @ (T[:3, 3] - P)).round(4).tolist(), "orientation_error_deg": round(turn, 2),
                "tool_axis_deg": round(tilt, 2), "gripper_opening": round(w.gripper_opening(), 3),
                "t_s": round(float(w.time - self._t_begin), 4)}

    def observe(self) -> None:
        """After every control period: closest approach, detachments and their cause, empty closes."""
        w = self.world
        held = self.gripper.held_fruit()
        if held is not None:
            self.grasped.add(held)
        attached = set(w.fruits_attached())
        for fruit_id in self._attached - attached:
            if fruit_id != held:
                self.knocked.add(fruit_id)
                if fruit_id == self.target:
                    self.knock_off = self._hand_before
        self._attached = attached
        self._hand_before = self.hand_at_target() if self.target in attached else None
        if w.gripper_target() < 0.5 and w.gripper_opening() < 0.05 and held is None:
            self.closed_empty = True
        if self.target is not None:
            self.min_distance = min(self.min_distance, w.tcp_fruit_distance(self.target))

    def fruits_left(self) -> list[int]:
        """Fruits still hanging on the tree."""
        return list(self.world.fruits_attached())

    def judge(self, tree_outcome: str, tree_reason: str | None) -> dict:
        binned = set(self.world.fruits_in_bin()) - self._binned_before
        success = self.target in binned
        approach = bool(self.min_distance <= self.approach_distance)
        verdict = {"fruit_id": self.target, "success": bool(success), "approach": approach, "reason": None,
                   "knocked_off": sorted(self.knocked), "min_distance_m": round(float(self.min_distance), 4),
                   "knock_off": self.knock_off}
        if success:
            return verdict
        others = (binned | self.grasped) - {self.target}
        if others:
            verdict.update(reason="wrong fruit", approach=False)
        elif self.target in self.knocked:
            verdict["reason"] = "knocked off"
        elif self.target in self.grasped:
            verdict["reason"] = "dropped"
        elif self.closed_empty:
            verdict["reason"] = "closed early/empty"
        else:
            verdict["reason"] = tree_reason or "unknown"
        return verdict
