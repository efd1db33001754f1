"""The scripted demonstrator: a chunk policy that plays the teleoperator (docs/design.md §6, §8).

From the harvest-point state e_t and the end-effector state x_t it does what a person with a leader
arm does: line the gripper up with the fruit on the approach axis (pre-grasp, fingers horizontal),
come in along that axis until the fingers enclose the fruit body, and close. It goes through the
same Policy interface as ACT, so it drives the same tree, records the demonstrations ACT learns
from, and runs `harvest-bt run harvest` until a learned policy exists.

The approach axis and the grasp orientation are :mod:`harvest_bt.method.approach`'s, the
convention of the scheduler's pre-grasp pose (eq. 8). Like a person it trusts the last known P̂
while the target is held (v = 0). Noise and speed are configurable; a seed makes it reproducible.
"""

from __future__ import annotations

import numpy as np

from harvest_bt.method.approach import approach_axis, grasp_orientation
from harvest_bt.method.params import EXECUTION, SCHEDULING
from harvest_bt.method.scheduling import pregrasp_position
from harvest_bt.method.transforms import matrix_to_rotvec, rotvec_to_matrix


class ScriptedDemonstrator:
    """Pre-grasp → in along the approach axis → close, as an H×7 chunk of base-frame displacements.

    ``speed`` (m/s) and ``rot_speed`` (rad/s) bound the motion per action at ``control_rate``;
    within ``slow_zone`` (m) of the grasp point it comes in at ``final_speed``, as a person does when
    the fingers reach the leaves around the fruit (a fast hand pushes leaves into the fruit);
    ``standoff`` is the pre-grasp distance before the harvest point (default: eq. 8's);
    ``grasp_depth`` how far past the harvest point (into the fruit body, along the axis) the TCP goes
    before closing, about the fruit radius; ``align_tolerance`` the lateral error under which the gripper comes in; ``noise`` the
    standard deviation of a per-action displacement error (m), as a hand would make. Within
    ``turn_zone`` (m) of the grasp point the hand keeps its orientation: a person lines the hand up on
    the way in and does not twist it among the leaves, where the turning fingers push the fruit off
    its stem (what knocked it off when the demonstrator took over from a learned policy that had come
    in with its hand 10–20° off, :mod:`harvest_bt.learning.collection.handover`); 0 turns it anywhere.

    ``part_at`` (m; 0: off) parts the leaves in front of the fruit, as a picker's fingers do: the
    hand comes in with the fingers nearly closed (``part_opening``), narrow enough for the gap between
    the leaves, stops ``part_at`` before P̂ (TCP; the fingertips 2 cm further, behind the leaf plane)
    and opens there, so the fingers push the leaves aside instead of pressing them into the fruit;
    then it comes in open and closes. It stands still while the fingers close or open (``grip_rate``:
    opening per second, the gripper's speed, as the chunk's own estimate; the next query reads the
    true opening from x_t). Open fingers pushed through front leaves wedge them against the fruit
    and knock it off (docs/design.md §7).
    """

    name = "scripted-demonstrator"

    def __init__(self, chunk_size: int = 100, control_rate: float = EXECUTION.control_rate, speed: float = 0.08,
                 rot_speed: float = 0.8, final_speed: float = 0.03, slow_zone: float = 0.08,
                 standoff: float = SCHEDULING.standoff, grasp_depth: float = 0.035,
                 align_tolerance: float = 0.01, close_tolerance: float = 0.006, noise: float = 0.0,
                 turn_zone: float = 0.0, part_at: float = 0.0, part_opening: float = 0.1,
                 grip_rate: float = 2.0, seed: int | None = None) -> None:
        self.chunk_size, self.control_rate = chunk_size, control_rate
        self.step, self.rot_step = speed / control_rate, rot_speed / control_rate
        self.final_step, self.slow_zone = final_speed / control_rate, slow_zone
        self.standoff, self.grasp_depth = standoff, grasp_depth
        self.align_tolerance, self.close_tolerance, self.noise = align_tolerance, close_tolerance, noise
        self.turn_zone = turn_zone
        self.part_at, self.part_opening, self.grip_step = part_at, part_opening, grip_rate / control_rate
        self.seed = seed
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        """Restart the noise sequence (one demonstration = one reset)."""
        self.rng = np.random.default_rng(self.seed)

    def predict(self, rgb: np.ndarray, x_t: np.ndarray, e_t: np.ndarray) -> np.ndarray:
        P = np.asarray(e_t[3:6], float)
        axis = approach_axis(P)
        pre = pregrasp_position(P, self.standoff)
        goal = P + self.grasp_depth * axis
        R_goal = grasp_orientation(axis)
        p = np.asarray(x_t[:3], float).copy()
        R = rotvec_to_matrix(np.asarray(x_t[3:6], float))
        g = float(x_t[6])
        closing = False
        coming_in = self._on_line(p, P, axis, self.align_tolerance * 2.0)
        chunk = np.zeros((self.chunk_size, 7))
        for i in range(self.chunk_size):
            coming_in = coming_in or self._on_line(p, P, axis, self.align_tolerance)
            closing = closing or np.linalg.norm(goal - p) <= self.close_tolerance
            target = goal if coming_in else pre
            step = self.final_step if coming_in and np.linalg.norm(goal - p) <= self.slow_zone else self.step
            grip, hold = (0.0, True) if closing else self._parting(p, P, axis, g, coming_in)
            delta = np.zeros(3) if hold else self._towards(p, target, step)
            if self.noise > 0 and not hold:
                delta = delta + self.rng.normal(0.0, self.noise, 3)
            d_rot = self._rotation_towards(R, R_goal) if np.linalg.norm(goal - p) > self.turn_zone else np.zeros(3)
            chunk[i, :3], chunk[i, 3:6], chunk[i, 6] = delta, d_rot, grip
            p = p + delta
            R = rotvec_to_matrix(d_rot) @ R
            g = g + float(np.clip(grip - g, -self.grip_step, self.grip_step))
        return chunk

    def _parting(self, p: np.ndarray, P: np.ndarray, axis: np.ndarray, g: float, coming_in: bool) -> tuple[float, bool]:
        """(gripper command, hold still) before the close: fingers open everywhere, or with ``part_at``
        nearly closed until the TCP is ``part_at`` before P̂ on the line, held there while they open."""
        if self.part_at <= 0:
            return 1.0, False
        if (p - P) @ axis < -self.part_at or not coming_in:
            return self.part_opening, coming_in and g > self.part_opening + 0.1
        return 1.0, g < 0.95

    def _on_line(self, p: np.ndarray, P: np.ndarray, axis: np.ndarray, tolerance: float) -> bool:
        """Within ``tolerance`` of the approach line, on the robot's side of the pre-grasp point or past it."""
        rel = p - P
        along = rel @ axis
        return np.linalg.norm(rel - along * axis) <= tolerance and along >= -self.standoff - tolerance

    @staticmethod
    def _towards(p: np.ndarray, target: np.ndarray, step: float) -> np.ndarray:
        delta = target - p
        n = np.linalg.norm(delta)
        return delta if n <= step else delta * (step / n)

    def _rotation_towards(self, R: np.ndarray, R_goal: np.ndarray) -> np.ndarray:
        r = matrix_to_rotvec(R_goal @ R.T)
        n = np.linalg.norm(r)
        return r if n <= self.rot_step else r * (self.rot_step / n)
