"""The chunk frame of policy actions (harvest_bt.learning.action_frames): the math against hand-computed
cases, the training view of a dataset, and the driver's conversion back to per-step actions."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from harvest_bt.learning import act
from harvest_bt.learning.action_frames import (POLICY_META_FILE, chunk_from_steps, chunk_targets,
                                               episode_poses, read_action_frame, steps_from_chunk)
from harvest_bt.learning.policies import LeRobotPolicy
from harvest_bt.method.transforms import apply_action, pose_to_matrix

from test_act import REPO, TINY, make_dataset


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


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("frames") / "ds", episodes=2, frames=20)


def test_the_training_view_gives_chunk_frame_targets_and_their_statistics(dataset):
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    meta = LeRobotDatasetMetadata(REPO, root=dataset)
    cfg = act.make_config("hp-act", meta, chunk_size=30, n_action_steps=30)
    steps_view = act.open_dataset(REPO, dataset, cfg)
    chunk_view = act.open_dataset(REPO, dataset, cfg, action_frame="chunk")
    for i in (0, 7, 19, 20, 33):
        per_step, chunk = steps_view[i], chunk_view[i]
        t = i % 20
        # the synthetic demo moves by a constant 0.1 P per step: entry τ is (τ + 1)·0.1 P until the end
        a = per_step["action"][0].numpy().astype(np.float64)
        held = np.minimum(np.arange(30) + 1, 20 - t)
        np.testing.assert_allclose(chunk["action"][:, :3].numpy(), held[:, None] * a[:3], rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(chunk["action"][:, 6].numpy(), per_step["action"][:, 6].numpy())
        assert torch.equal(chunk["action_is_pad"], per_step["action_is_pad"])
    stats = chunk_view.action_target_stats()
    every = np.concatenate([chunk_view[i]["action"].numpy() for i in range(len(chunk_view))]).astype(np.float64)
    np.testing.assert_allclose(stats["mean"], every.mean(0), rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(stats["std"], every.std(0), rtol=1e-3, atol=1e-6)
    np.testing.assert_allclose(stats["max"], every.max(0), rtol=1e-5, atol=1e-7)
    assert int(stats["count"][0]) == len(every)
    with pytest.raises(ValueError, match="fast_chunks"):
        act.open_dataset(REPO, dataset, cfg, fast_chunks=False, action_frame="chunk")
    with pytest.raises(ValueError, match="action_frame must be"):
        act.open_dataset(REPO, dataset, cfg, action_frame="absolute")


def test_a_chunk_frame_checkpoint_says_so_and_the_driver_returns_per_step_actions(dataset, tmp_path):
    out = tmp_path / "run"
    report = act.train(dataset, REPO, out, steps=2, batch_size=4, save_every=2, progress=False,
                       action_frame="chunk", **TINY)
    assert json.loads((out / act.TRAIN_SETTINGS_FILE).read_text())["action_frame"] == "chunk"
    assert read_action_frame(report.checkpoint) == "chunk"
    # the saved normaliser has the chunk-frame statistics, not the per-step action's
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    view = act.open_dataset(REPO, dataset, act.make_config("hp-act", LeRobotDatasetMetadata(REPO, root=dataset)),
                            action_frame="chunk")
    from lerobot.policies import make_pre_post_processors

    policy = LeRobotPolicy.from_checkpoint(out)
    _, post = make_pre_post_processors(policy.config, pretrained_path=str(report.checkpoint))
    np.testing.assert_allclose(post(torch.zeros(1, 100, 7))[0, 0].numpy(), view.action_target_stats()["mean"],
                               atol=1e-6)
    assert policy.action_frame == "chunk"
    rgb = np.full((480, 640, 3), 128, np.uint8)
    x_t, e_t = np.r_[np.zeros(6), 1.0], np.array([0.05, -0.03, 0.02, 0.05, -0.03, 0.02, 1.0, 0.9])
    steps = policy.predict(rgb, x_t, e_t)
    policy.action_frame = "step"  # the raw prediction, as a per-step checkpoint would return it
    raw = policy.predict(rgb, x_t, e_t)
    np.testing.assert_allclose(steps, steps_from_chunk(raw), atol=1e-9)
    # a compact export carries the setting; a resume keeps the run's frame whatever is asked
    compact = act.export_compact(out, tmp_path / "compact")
    assert read_action_frame(compact) == "chunk"
    act.train(dataset, REPO, out, steps=3, batch_size=4, save_every=3, progress=False, resume=True,
              action_frame="step")
    assert read_action_frame(out / "checkpoints/last/pretrained_model") == "chunk"
    # the default is the chunk frame; a per-step run's checkpoints say "step"
    plain = act.train(dataset, REPO, tmp_path / "plain", steps=1, batch_size=4, save_every=1, progress=False, **TINY)
    assert read_action_frame(plain.checkpoint) == "chunk"
    stepwise = act.train(dataset, REPO, tmp_path / "stepwise", steps=1, batch_size=4, save_every=1, progress=False,
                         action_frame="step", **TINY)
    assert read_action_frame(stepwise.checkpoint) == "step"
    assert LeRobotPolicy.from_checkpoint(stepwise.checkpoint).action_frame == "step"


def test_checkpoints_without_the_file_are_per_step_and_a_bad_file_is_one_line(tmp_path):
    assert read_action_frame(tmp_path) == "step"
    (tmp_path / POLICY_META_FILE).write_text('{"action_frame": "absolute"}')
    with pytest.raises(ValueError, match=POLICY_META_FILE) as err:
        read_action_frame(tmp_path)
    assert "\n" not in str(err.value)
    (tmp_path / POLICY_META_FILE).write_text("{not json")
    with pytest.raises(ValueError, match=POLICY_META_FILE):
        read_action_frame(tmp_path)
