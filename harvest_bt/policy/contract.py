"""A checkpoint's action contract, for code that runs it through LeRobot directly (docs/design.md §3).

A harvest-bt checkpoint trained in the "chunk" action frame (the shipped hp-act is) predicts, under the
``action`` feature, each entry **relative to the commanded pose at the query** — c_τ, the pose after
τ + 1 steps — while the datasets harvest-bt writes store ``action`` as a **per-step** displacement
[Δp, Δr, g] (:mod:`.action_frames`). LeRobot reads neither :data:`~.action_frames.POLICY_META_FILE`
nor the model card, so ``ACTPolicy.select_action`` / ``predict_action_chunk`` outputs (after the
checkpoint's postprocessor) are chunk-frame poses, not steps: applied as per-step deltas they
overshoot (entry 49 of a 0.34 m approach is 0.34 m, its step 7 mm). These helpers turn them into
the per-step actions the harvest-bt Motion executes (p' = p + Δp, R' = Exp(Δr)·R, g the opening),
the same conversion :class:`~.lerobot.LeRobotPolicy` makes:

- :func:`executable_actions` for a whole chunk (``predict_action_chunk``, H×7);
- :class:`SelectActionSteps` for LeRobot's one-action-at-a-time loop (``select_action``, whose queue
  pops ``n_action_steps`` entries of each chunk in order).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from .action_frames import check_action_frame, read_action_frame, steps_from_chunk


def action_frame_of(checkpoint: str | Path) -> str:
    """"chunk" or "step": what a checkpoint's ``action`` outputs are relative to (a ``pretrained_model``
    folder, or ``shipped:NAME``)."""
    from .checkpoints import resolve_pretrained_dir

    return read_action_frame(resolve_pretrained_dir(checkpoint))


def executable_actions(chunk, action_frame: str) -> np.ndarray:
    """Per-step actions (H×7 float64) from one chunk of a checkpoint's postprocessed ``action`` outputs
    (H×7, or 1×H×7 as ``predict_action_chunk`` returns; a torch tensor or an array)."""
    if hasattr(chunk, "detach"):
        chunk = chunk.detach().cpu().numpy()
    chunk = np.asarray(chunk, dtype=np.float64)
    if chunk.ndim == 3 and chunk.shape[0] == 1:
        chunk = chunk[0]
    if chunk.ndim != 2 or chunk.shape[1] != 7:
        raise ValueError(f"a chunk of actions must be H×7 (or 1×H×7), got shape {chunk.shape}")
    return steps_from_chunk(chunk) if check_action_frame(action_frame) == "chunk" else chunk


class SelectActionSteps:
    """Turns a stream of ``select_action`` outputs into per-step actions.

    LeRobot's ACT predicts a chunk when its queue is empty and then pops ``n_action_steps`` of its
    entries, one per call; in the chunk frame each is relative to the pose at that chunk's query, so
    the step is the entry relative to the one before it (the query pose for the first of a chunk).
    Call :meth:`reset` when the policy is reset (``policy.reset()``, a new attempt).
    """

    def __init__(self, n_action_steps: int, action_frame: str) -> None:
        if n_action_steps < 1:
            raise ValueError(f"n_action_steps must be at least 1, got {n_action_steps}")
        self.n_action_steps = int(n_action_steps)
        self.action_frame = check_action_frame(action_frame)
        self.reset()

    def reset(self) -> None:
        self._index = 0
        self._previous: np.ndarray | None = None

    def __call__(self, action) -> np.ndarray:
        """The per-step action (7,) for the next ``select_action`` output ((7,) or (1, 7))."""
        if hasattr(action, "detach"):
            action = action.detach().cpu().numpy()
        action = np.asarray(action, dtype=np.float64).reshape(-1)
        if action.shape != (7,):
            raise ValueError(f"an action must have 7 entries, got {action.shape[0]}")
        if self.action_frame == "step":
            return action
        if self._index % self.n_action_steps == 0:
            self._previous = None  # the first entry of a new chunk: relative to its query pose
        self._index += 1
        step = action.copy()
        if self._previous is not None:
            step[:3] = action[:3] - self._previous[:3]
            step[3:6] = (Rotation.from_rotvec(action[3:6]) * Rotation.from_rotvec(self._previous[3:6]).inv()).as_rotvec()
        self._previous = action
        return step
