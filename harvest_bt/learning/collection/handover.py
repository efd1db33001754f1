"""Recovery demonstrations: a learned policy drives the start of an attempt, the demonstrator finishes it.

Behaviour cloning on the demonstrator's own trajectories never shows the states a learned policy
drifts into: the hand 1–3 cm off the approach line near the fruit, where the shipped policy closes
and knocks the fruit off. DAgger (Ross, Gordon & Bagnell, 2011) labels the learner's own states with
the expert's actions. With action chunks a per-state label is not enough (ACT learns H = 100 steps
from every frame), so here the expert takes the arm over: :class:`HandoverPolicy` lets the learner
drive for ``handover_step`` executed actions, then the scripted demonstrator plans from wherever
the learner left the hand and finishes the attempt. Recorded from the handover on, the attempt is a
demonstration whose every chunk is the demonstrator's own consistent plan, starting from a state the
learner reached (``harvest-bt collect --learner CKPT``, :mod:`.collect`).

The handover can fall inside a learner chunk (the tree executes k of its H actions before asking
again): the chunk returned then is the learner's first actions up to the handover and, after them,
the demonstrator's plan from the pose those actions reach (``p' = p + Δp``, ``R' = Exp(Δr)·R``,
docs/design.md §3), so the arm is handed over at exactly that step without re-querying.

The learner need not be a learned policy: :class:`OffsetDemonstrator` is the scripted demonstrator
aiming a fixed distance off the approach line (``harvest-bt collect --offset``). A learned policy
drifts 1–2 cm sideways in the last chunk before the close and then corrects only a seventh of
that offset (measured on the shipped hp-act: the policy's 50-step sideways motion against the
offset it is given, 0–8 cm before the harvest point, regresses with slope 0.14, the demonstrator's
0.93), because in the demonstrations the hand is on the line there (0.8 % of those frames are more
than 8 mm off it): nothing teaches the correction. Handed over from an offset approach, every
recovery demonstration shows it, from the range of offsets where the fruit is knocked off.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import py_trees

from harvest_bt import blackboard as bbk
from harvest_bt.method.approach import approach_frame
from harvest_bt.method.state import ee_state, harvest_point_state
from harvest_bt.method.transforms import matrix_to_rotvec, rotvec_to_matrix



def state_after(x_t: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """x_t = [p, r, g] after executing per-step displacements ``actions`` (n×7) from it (docs/design.md §3:
    p' = p + Δp, R' = Exp(Δr)·R, g the last action's target; unchanged for n = 0)."""
    x_t = np.asarray(x_t, dtype=float)
    p, R, g = x_t[:3].copy(), rotvec_to_matrix(x_t[3:6]), float(x_t[6])
    for a in np.asarray(actions, dtype=float).reshape(-1, 7):
        p = p + a[:3]
        R = rotvec_to_matrix(a[3:6]) @ R
        g = float(a[6])
    return ee_state(p, matrix_to_rotvec(R), g)


class HandoverPolicy:
    """The ``learner`` for the first ``handover_step`` executed actions of an attempt, then ``expert``.

    ``steps_executed`` tells how many actions the arm has executed in this attempt (the recorder's
    count: :class:`~.recorder.DemoRecorder`), so the handover does not depend on the tree's k.
    ``handover_step`` is a step, or a callable giving the step of the attempt in progress (a handover
    on every attempt of a multi-attempt run: :class:`AttemptProgress`).
    A learner chunk that is malformed or not finite is returned as it is, for QueryPolicy to refuse
    (the attempt fails, the try is dropped). ``uses_masks`` follows the learner (the act-mask
    baseline needs the mask image; the demonstrator never looks at it).
    """

    def __init__(self, learner: Any, expert: Any, handover_step: int | Callable[[], int],
                 steps_executed: Callable[[], int]) -> None:
        if not callable(handover_step) and int(handover_step) < 0:
            raise ValueError(f"handover_step must be ≥ 0, got {handover_step}")
        self.learner, self.expert = learner, expert
        self._handover_step = handover_step if callable(handover_step) else (lambda step=int(handover_step): step)
        self.steps_executed = steps_executed
        self.uses_masks = bool(getattr(learner, "uses_masks", False))
        self.chunk_size = int(getattr(expert, "chunk_size", 100))
        at = "a step drawn per attempt" if callable(handover_step) else f"step {int(handover_step)}"
        self.name = f"handover ({getattr(learner, 'name', 'learner')} → {getattr(expert, 'name', 'expert')} at {at})"

    @property
    def handover_step(self) -> int:
        """The handover step of the attempt in progress."""
        return int(self._handover_step())

    def reset(self) -> None:
        for policy in (self.learner, self.expert):
            reset = getattr(policy, "reset", None)
            if reset is not None:
                reset()

    @property
    def handed_over(self) -> bool:
        """Whether the demonstrator has the arm (the handover step has been executed)."""
        return self.steps_executed() >= self.handover_step

    def predict(self, rgb: np.ndarray, x_t: np.ndarray, e_t: np.ndarray, masks: np.ndarray | None = None) -> np.ndarray:
        left = self.handover_step - int(self.steps_executed())
        if left <= 0:
            return np.asarray(self.expert.predict(rgb, x_t, e_t), dtype=float)
        chunk = self.learner.predict(rgb, x_t, e_t, masks=masks) if self.uses_masks else \
            self.learner.predict(rgb, x_t, e_t)
        chunk = np.asarray(chunk, dtype=float)
        if chunk.ndim != 2 or chunk.shape[1] != 7 or not np.all(np.isfinite(chunk)) or left >= len(chunk):
            return chunk
        head = chunk[:left]
        x_after = state_after(x_t, head)
        P_hat = np.asarray(e_t, dtype=float)[3:6]
        e_after = harvest_point_state(P_hat, x_after[:3], bool(e_t[6] > 0.5), float(e_t[7]))
        tail = np.asarray(self.expert.predict(rgb, x_after, e_after), dtype=float)
        return np.concatenate([head, tail])[:max(len(chunk), self.chunk_size)]


class AttemptProgress:
    """Where the attempt in progress of a multi-attempt run stands, for a handover on every attempt:
    its number (1, 2, …: the blackboard's attempt index, which StartAttempt counts) and the actions
    executed in it (the recorder's frames stamped since the attempt's start, ``/target/t_start``).

    An action the motion driver rejects is not a frame and is not counted: it ends the attempt.
    """

    def __init__(self, recorder: Any) -> None:
        self.recorder = recorder
        self._client: py_trees.blackboard.Client | None = None

    def _blackboard(self) -> py_trees.blackboard.Client:
        # Created on first use: run_tree clears py_trees' process-wide blackboard before it ticks.
        if self._client is None:
            client = py_trees.blackboard.Client(name="harvest-bt-attempt-progress")
            for key in (bbk.ATTEMPT_INDEX, bbk.T_START):
                client.register_key(key=key, access=py_trees.common.Access.READ)
            self._client = client
        return self._client

    def _read(self, key: str, default: float) -> float:
        bb = self._blackboard()
        value = bb.get(key) if bb.exists(key) else None
        return default if value is None else float(value)

    def attempt(self) -> int:
        """The number of the attempt in progress (1 for the first; 0 before any started)."""
        return int(self._read(bbk.ATTEMPT_INDEX, 0))

    def steps(self) -> int:
        """Actions executed in the attempt in progress."""
        t_start = self._read(bbk.T_START, float("-inf"))
        return sum(1 for frame in self.recorder.frames if frame.stamp >= t_start)


def offset_vector(P: np.ndarray, magnitude: float, angle: float) -> np.ndarray:
    """The displacement ``magnitude`` (m) perpendicular to the approach axis at P, at ``angle`` (rad)
    from the horizontal side direction (z × axis) towards up: 0 moves the aim sideways, π/2 up."""
    _, side, up = approach_frame(P)
    return float(magnitude) * (np.cos(angle) * side + np.sin(angle) * up)


def draw_offset(seed: int, offset: tuple[float, float]) -> tuple[float, float]:
    """(magnitude, angle) of the try seeded ``seed``: magnitude uniform in ``offset`` = (min, max) m,
    angle uniform on the circle."""
    rng = np.random.default_rng([int(seed), 0x0FF5])
    low, high = offset
    return float(rng.uniform(low, high)), float(rng.uniform(0.0, 2.0 * np.pi))


class OffsetDemonstrator:
    """The scripted demonstrator aiming at P̂ + δ instead of P̂: δ is ``magnitude`` perpendicular to
    the approach axis at ``angle`` (:func:`offset_vector`), the same for the whole attempt, so the hand
    comes in parallel to the approach line, ``magnitude`` off it, as a drifting learner does.

    It sees e_t with P̂ (and P̂ − p) moved by δ; everything else is the wrapped demonstrator's own.
    """

    uses_masks = False

    def __init__(self, demonstrator: Any, magnitude: float, angle: float) -> None:
        if not np.isfinite(magnitude) or magnitude < 0:
            raise ValueError(f"offset magnitude must be a distance ≥ 0 (m), got {magnitude!r}")
        self.demonstrator, self.magnitude, self.angle = demonstrator, float(magnitude), float(angle)
        self.chunk_size = int(getattr(demonstrator, "chunk_size", 100))
        self.name = f"offset demonstrator ({self.magnitude * 100:.1f} cm at {np.degrees(self.angle):.0f}°)"

    def reset(self) -> None:
        reset = getattr(self.demonstrator, "reset", None)
        if reset is not None:
            reset()

    def predict(self, rgb: np.ndarray, x_t: np.ndarray, e_t: np.ndarray) -> np.ndarray:
        e = np.asarray(e_t, dtype=float).copy()
        delta = offset_vector(e[3:6], self.magnitude, self.angle)
        e[:3] += delta
        e[3:6] += delta
        return np.asarray(self.demonstrator.predict(rgb, x_t, e), dtype=float)
