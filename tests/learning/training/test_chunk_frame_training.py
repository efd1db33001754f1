"""Training in the chunk frame (harvest_bt.policy.action_frames through harvest_bt.learning.training):
the training view of a dataset gives chunk-frame targets and their statistics, a chunk-frame
checkpoint says so, and the driver turns its prediction back into per-step actions."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from harvest_bt.learning.training.data import open_dataset
from harvest_bt.learning.training.export import export_compact
from harvest_bt.learning.training.factory import make_config
from harvest_bt.learning.training.train import TRAIN_SETTINGS_FILE, train
from harvest_bt.policy.action_frames import read_action_frame, steps_from_chunk
from harvest_bt.policy.lerobot import LeRobotPolicy

from tiny_lerobot import REPO, TINY, make_dataset


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("frames") / "ds", episodes=2, frames=20)


def test_the_training_view_gives_chunk_frame_targets_and_their_statistics(dataset):
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    meta = LeRobotDatasetMetadata(REPO, root=dataset)
    cfg = make_config("hp-act", meta, chunk_size=30, n_action_steps=30)
    steps_view = open_dataset(REPO, dataset, cfg)
    chunk_view = open_dataset(REPO, dataset, cfg, action_frame="chunk")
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
        open_dataset(REPO, dataset, cfg, fast_chunks=False, action_frame="chunk")
    with pytest.raises(ValueError, match="action_frame must be"):
        open_dataset(REPO, dataset, cfg, action_frame="absolute")


def test_a_chunk_frame_checkpoint_says_so_and_the_driver_returns_per_step_actions(dataset, tmp_path):
    out = tmp_path / "run"
    report = train(dataset, REPO, out, steps=2, batch_size=4, save_every=2, progress=False,
                       action_frame="chunk", **TINY)
    assert json.loads((out / TRAIN_SETTINGS_FILE).read_text())["action_frame"] == "chunk"
    assert read_action_frame(report.checkpoint) == "chunk"
    # the saved normaliser has the chunk-frame statistics, not the per-step action's
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    view = open_dataset(REPO, dataset, make_config("hp-act", LeRobotDatasetMetadata(REPO, root=dataset)),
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
    compact = export_compact(out, tmp_path / "compact")
    assert read_action_frame(compact) == "chunk"
    train(dataset, REPO, out, steps=3, batch_size=4, save_every=3, progress=False, resume=True,
              action_frame="step")
    assert read_action_frame(out / "checkpoints/last/pretrained_model") == "chunk"
    # the default is the chunk frame; a per-step run's checkpoints say "step"
    plain = train(dataset, REPO, tmp_path / "plain", steps=1, batch_size=4, save_every=1, progress=False, **TINY)
    assert read_action_frame(plain.checkpoint) == "chunk"
    stepwise = train(dataset, REPO, tmp_path / "stepwise", steps=1, batch_size=4, save_every=1, progress=False,
                         action_frame="step", **TINY)
    assert read_action_frame(stepwise.checkpoint) == "step"
    assert LeRobotPolicy.from_checkpoint(stepwise.checkpoint).action_frame == "step"
