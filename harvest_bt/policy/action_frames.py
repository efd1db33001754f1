"""What a policy's action chunk is relative to: every step to the one before, or all to the chunk's start.

The tree executes a chunk of H per-step displacements (docs/design.md §3: a_τ = [Δp, Δr, g], applied to the
previous commanded pose, R' = Exp(Δr)·R), and demonstrations record them so. A policy can learn that
chunk in either of two frames (``action_frame`` of a training run, saved with its checkpoint):

- ``"step"``: the chunk as recorded, each displacement relative to the commanded pose before it.
  The pose reached after τ steps is the sum of τ predictions, so their errors add up over the k = 50
  executed steps: a bias of 0.2 mm per step is 1 cm at the fruit, which is what knocks it off.
- ``"chunk"`` (the default): every entry relative to the commanded pose at the query, c_τ = pose after
  executing a_t … a_{t+τ} relative to the pose before a_t (Δp the summed displacement, Δr the rotation
  vector of Exp(Δr_{t+τ})···Exp(Δr_t), g as recorded). The loss then weighs the error of each pose the
  arm will be sent to, and the last ones can copy the gripper-to-harvest-point vector of e_t directly
  (the paper's "the predicted displacements are added to the current pose", §III-E). The policy driver
  turns the prediction back into per-step displacements (:func:`steps_from_chunk`), so the tree, the
  executor and the Policy interface see the same H×7 chunk as ever, and executing it reaches
  pose_t ⊕ c_τ exactly at step τ.

Why "chunk" is the default (measured, hp-act): the demonstrator turns the hand onto the grasp
orientation in the first 10–25 actions of an attempt and then holds it, so in the per-step frame a
turn is a nonzero rotation in under 1 % of the (frame, chunk entry) targets, and under ACT's L1 loss
(the conditional median) every per-step checkpoint trained here learned no turn at all: from the
home pose the hand stayed at the home orientation whatever the fruit's bearing (`eval --queries`:
turn taken 0.00), up to 23° off at the close, which is what knocked most of their fruit off. In the
chunk frame every entry after the turn carries it, and the same data gave a policy that turns (turn
taken 0.71 after 2,000 steps, 0.88 after 3,000) and succeeds in 96 % of the held-out cases where
the per-step policies reached 86–91 %. On the first 100 demonstrations, before the demonstrator
turned the hand slowly enough to imitate, the two frames had come out level.

Past an episode's end the chunk is held: the arm stays at the episode's last commanded pose with the
last gripper target (what the demonstration did once the fruit was held).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

ACTION_FRAMES = ("step", "chunk")
DEFAULT_ACTION_FRAME = "chunk"
#: Saved next to a checkpoint's config.json: what harvest-bt needs to run it that LeRobot's config has no
#: field for ({"action_frame": ...}). A checkpoint without it predicts per-step actions ("step").
POLICY_META_FILE = "harvest_bt_policy.json"


def check_action_frame(frame: str) -> str:
    """``frame`` if it is one of :data:`ACTION_FRAMES`, else a one-line ValueError."""
    if frame not in ACTION_FRAMES:
        raise ValueError(f"action_frame must be one of {', '.join(ACTION_FRAMES)}, got {frame!r}")
    return frame


def episode_poses(actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The commanded poses of one episode from its per-step actions (n×7): positions (n+1)×3 and
    rotations (n+1)×3×3, pose 0 the reference before the first action (origin, identity), pose i+1
    the one after action i (p' = p + Δp, R' = Exp(Δr)·R)."""
    actions = np.asarray(actions, dtype=np.float64)
    n = len(actions)
    positions = np.zeros((n + 1, 3))
    positions[1:] = np.cumsum(actions[:, :3], axis=0)
    rotations = np.empty((n + 1, 3, 3))
    rotations[0] = np.eye(3)
    steps = Rotation.from_rotvec(actions[:, 3:6]).as_matrix() if n else np.empty((0, 3, 3))
    for i in range(n):
        rotations[i + 1] = steps[i] @ rotations[i]
    return positions, rotations


def chunk_targets(positions: np.ndarray, rotations: np.ndarray, gripper: np.ndarray, t: int,
                  offsets: np.ndarray) -> np.ndarray:
    """The chunk-frame targets (len(offsets)×7) for the query at episode step ``t``: entry j is the pose
    after action t + offsets[j] relative to the pose before action t, and that action's gripper target.
    Offsets past the episode's end hold its last pose and gripper target (see the module doc);
    ``positions``/``rotations`` are :func:`episode_poses` of the episode, ``gripper`` its n targets."""
    n = len(gripper)
    after = np.clip(t + np.asarray(offsets) + 1, 0, n)
    out = np.empty((len(after), 7))
    out[:, :3] = positions[after] - positions[t]
    out[:, 3:6] = Rotation.from_matrix(rotations[after] @ rotations[t].T).as_rotvec()
    out[:, 6] = np.asarray(gripper)[np.clip(after - 1, 0, n - 1)]
    return out


def steps_from_chunk(chunk: np.ndarray) -> np.ndarray:
    """Per-step displacements (H×7, docs/design.md §3) that, executed from the pose at the query, reach each
    chunk-frame target c_τ at step τ: Δp_τ = c_τ − c_{τ−1}, Exp(Δr_τ) = Exp(c_τ) Exp(c_{τ−1})ᵀ
    (c_{−1} = the query pose itself), g as predicted."""
    chunk = np.asarray(chunk, dtype=np.float64)
    out = np.empty_like(chunk)
    out[:, :3] = np.diff(chunk[:, :3], axis=0, prepend=np.zeros((1, 3)))
    R = Rotation.from_rotvec(chunk[:, 3:6]).as_matrix()
    previous = np.concatenate([np.eye(3)[None], R[:-1]])
    out[:, 3:6] = Rotation.from_matrix(R @ np.transpose(previous, (0, 2, 1))).as_rotvec()
    out[:, 6] = chunk[:, 6]
    return out


def chunk_from_steps(steps: np.ndarray) -> np.ndarray:
    """The inverse of :func:`steps_from_chunk`: the chunk-frame targets of H per-step displacements."""
    positions, rotations = episode_poses(steps)
    return chunk_targets(positions, rotations, np.asarray(steps)[:, 6], 0, np.arange(len(steps)))


def write_policy_meta(pretrained_dir: str | Path, action_frame: str) -> None:
    """Save :data:`POLICY_META_FILE` next to a checkpoint's config.json."""
    path = Path(pretrained_dir) / POLICY_META_FILE
    path.write_text(json.dumps({"action_frame": check_action_frame(action_frame)}, indent=1) + "\n")


def read_action_frame(pretrained_dir: str | Path) -> str:
    """The action frame a checkpoint predicts in: its :data:`POLICY_META_FILE`'s, "step" without one
    (checkpoints from before the choice existed); a one-line ValueError naming the file when bad."""
    path = Path(pretrained_dir) / POLICY_META_FILE
    if not path.is_file():
        return "step"
    try:
        frame = json.loads(path.read_text()).get("action_frame", "step")
        return check_action_frame(frame)
    except (json.JSONDecodeError, AttributeError, ValueError) as err:
        raise ValueError(f"{path}: {err}") from err
