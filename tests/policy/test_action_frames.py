"""The chunk frame of policy actions (harvest_bt.policy.action_frames): the math against hand-computed
cases, and what a checkpoint without the file predicts in (the training view and the driver's
conversion are tests/learning/training/test_chunk_frame_training.py)."""

from __future__ import annotations

import numpy as np
import pytest

from harvest_bt.method.transforms import apply_action, pose_to_matrix
from harvest_bt.policy.action_frames import (POLICY_META_FILE, chunk_from_steps, chunk_targets, episode_poses,
                                             read_action_frame, steps_from_chunk)


def rz(angle: float) -> list[float]:
    return [0.0, 0.0, angle]


# three steps: +1 cm x, +2 cm y with a 0.1 rad turn about z, 0.2 rad more about z and close
STEPS = np.array([[0.01, 0.0, 0.0, *rz(0.0), 1.0],
                  [0.0, 0.02, 0.0, *rz(0.1), 1.0],
                  [0.0, 0.0, 0.0, *rz(0.2), 0.0]])


def test_chunk_entries_are_the_poses_reached_relative_to_the_query():
    chunk = chunk_from_steps(STEPS)
    np.testing.assert_allclose(chunk[:, :3], [[0.01, 0, 0], [0.01, 0.02, 0], [0.01, 0.02, 0]], atol=1e-12)
    np.testing.assert_allclose(chunk[:, 3:6], [rz(0.0), rz(0.1), rz(0.3)], atol=1e-12)  # turns about z add
    np.testing.assert_array_equal(chunk[:, 6], [1.0, 1.0, 0.0])
    np.testing.assert_allclose(steps_from_chunk(chunk), STEPS, atol=1e-12)


def test_a_query_later_in_the_episode_is_relative_to_its_own_pose_and_held_past_the_end():
    positions, rotations = episode_poses(STEPS)
    assert positions.shape == (4, 3) and rotations.shape == (4, 3, 3)
    out = chunk_targets(positions, rotations, STEPS[:, 6], 1, np.arange(4))
    # from step 1: +2 cm y (turn 0.1), then the turn of 0.2, then held (the episode has ended)
    np.testing.assert_allclose(out[:, :3], [[0, 0.02, 0]] * 4, atol=1e-12)
    np.testing.assert_allclose(out[:, 3:6], [rz(0.1), rz(0.3), rz(0.3), rz(0.3)], atol=1e-12)
    np.testing.assert_array_equal(out[:, 6], [1.0, 0.0, 0.0, 0.0])


def test_rotations_compose_in_the_base_frame_like_the_executor():
    """Executing steps_from_chunk(c) with the executor's rule (R' = Exp(Δr)·R, p' = p + Δp) from any pose
    reaches that pose ⊕ c_τ at every step τ, for rotations about different axes (non-commuting)."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(3)
    chunk = chunk_from_steps(np.concatenate([rng.normal(0, 0.004, (60, 3)), rng.normal(0, 0.05, (60, 3)),
                                             rng.uniform(0, 1, (60, 1))], axis=1))
    start = pose_to_matrix(np.array([0.4, -0.1, 0.6]), np.array([0.3, -0.5, 1.2]))
    T = start.copy()
    for tau, step in enumerate(steps_from_chunk(chunk)):
        T = apply_action(T, step)
        np.testing.assert_allclose(T[:3, 3], start[:3, 3] + chunk[tau, :3], atol=1e-12)
        np.testing.assert_allclose(T[:3, :3], Rotation.from_rotvec(chunk[tau, 3:6]).as_matrix() @ start[:3, :3],
                                   atol=1e-12)


def test_checkpoints_without_the_file_are_per_step_and_a_bad_file_is_one_line(tmp_path):
    assert read_action_frame(tmp_path) == "step"
    (tmp_path / POLICY_META_FILE).write_text('{"action_frame": "absolute"}')
    with pytest.raises(ValueError, match=POLICY_META_FILE) as err:
        read_action_frame(tmp_path)
    assert "\n" not in str(err.value)
    (tmp_path / POLICY_META_FILE).write_text("{not json")
    with pytest.raises(ValueError, match=POLICY_META_FILE):
        read_action_frame(tmp_path)
