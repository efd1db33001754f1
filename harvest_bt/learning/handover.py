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
DESIGN §3), so the arm is handed over at exactly that step without re-querying.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from harvest_bt.method.state import ee_state, harvest_point_state
from harvest_bt.method.transforms import matrix_to_rotvec, rotvec_to_matrix


def state_after(x_t: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """x_t = [p, r, g] after executing per-step displacements ``actions`` (n×7) from it (DESIGN §3:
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
    A learner chunk that is malformed or not finite is returned as it is, for QueryPolicy to refuse
    (the attempt fails, the try is dropped). ``uses_masks`` follows the learner (the act-mask
    baseline needs the mask image; the demonstrator never looks at it).
    """

    def __init__(self, learner: Any, expert: Any, handover_step: int, steps_executed: Callable[[], int]) -> None:
        if int(handover_step) < 0:
            raise ValueError(f"handover_step must be ≥ 0, got {handover_step}")
        self.learner, self.expert = learner, expert
        self.handover_step = int(handover_step)
        self.steps_executed = steps_executed
        self.uses_masks = bool(getattr(learner, "uses_masks", False))
        self.chunk_size = int(getattr(expert, "chunk_size", 100))
        self.name = f"handover ({getattr(learner, 'name', 'learner')} → {getattr(expert, 'name', 'expert')} " \
                    f"at step {self.handover_step})"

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
