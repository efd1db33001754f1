"""The docs/design.md §8 baselines through harvest_bt.learning.training and harvest_bt.policy:
LeRobot's Diffusion Policy (trained, checkpointed, resumed and run through LeRobotPolicy on a tiny
dataset) and SmolVLA (stops with one line when its pretrained VLM is not in the local Hugging Face
cache; names the snapshot it found and leaves the environment as it was)."""

from __future__ import annotations

import importlib.util
import json
import os

import numpy as np
import pytest

pytest.importorskip("diffusers", reason="the diffusion baseline needs lerobot[diffusion]")

from harvest_bt.learning.training.configuration_smolvla import SMOLVLA_VLM  # noqa: E402
from harvest_bt.learning.training.factory import make_config  # noqa: E402
from harvest_bt.learning.training.hf_cache import find_local_model  # noqa: E402
from harvest_bt.learning.training.train import train  # noqa: E402
from harvest_bt.policy.checkpoints import method_of  # noqa: E402
from harvest_bt.policy.features import IMAGE_KEY, STATE_KEY  # noqa: E402
from harvest_bt.policy.lerobot import LeRobotPolicy  # noqa: E402

from tiny_lerobot import E_T, REPO, RGB, SHAPE, X_T, make_dataset  # noqa: E402  (tests/ is on sys.path)

#: A CPU-tiny diffusion model for tests (the real defaults are DIFFUSION_DEFAULTS of
#: harvest_bt.learning.training.configuration_diffusion).
TINY = {"down_dims": (16, 32, 64), "diffusion_step_embed_dim": 16, "spatial_softmax_num_keypoints": 8,
        "n_groups": 4, "num_inference_steps": 4}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("diff") / "ds")


@pytest.fixture(scope="module")
def trained(dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("diff") / "run"
    return train(dataset, REPO, out, method="diffusion", steps=2, batch_size=2, save_every=1,
                     log_every=1, seed=0, progress=False, **TINY)


def test_diffusion_config_is_rgb_and_state_with_a_chunk_the_tree_can_execute(dataset):
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    cfg = make_config("diffusion", LeRobotDatasetMetadata(REPO, root=dataset))
    assert cfg.type == "diffusion" and method_of(cfg) == "diffusion"
    assert set(cfg.input_features) == {IMAGE_KEY, STATE_KEY}
    assert (cfg.n_obs_steps, cfg.horizon, cfg.n_action_steps) == (1, 64, 56)
    assert cfg.n_action_steps >= 50 and cfg.drop_n_last_frames == 8
    assert cfg.pretrained_backbone_weights is None and cfg.use_group_norm and cfg.crop_shape is None
    assert cfg.push_to_hub is False and cfg.num_inference_steps == 10
    with pytest.raises(ValueError, match="n_action_steps"):
        make_config("diffusion", LeRobotDatasetMetadata(REPO, root=dataset), chunk_size=48,
                        n_action_steps=56)


def test_diffusion_trains_checkpoints_and_resumes(dataset, trained, tmp_path):
    assert (trained.method, trained.step, trained.optimizer_steps) == ("diffusion", 2, 2)
    assert [c.name for c in trained.checkpoints] == ["000001", "000002"]
    pm = trained.checkpoint
    for f in ("config.json", "model.safetensors", "train_config.json", "policy_preprocessor.json"):
        assert (pm / f).is_file(), f
    assert json.loads((pm / "config.json").read_text())["type"] == "diffusion"
    assert all(np.isfinite(h["loss"]) and h["l1"] is None for h in trained.history)
    # resume from step 1 reaches the same weights as the straight run
    out = tmp_path / "resumed"
    train(dataset, REPO, out, method="diffusion", steps=1, batch_size=2, save_every=1, seed=0,
              progress=False, **TINY)
    second = train(dataset, REPO, out, steps=2, batch_size=2, save_every=1, seed=0, progress=False,
                       resume=True)
    assert (second.start_step, second.step, second.method) == (1, 2, "diffusion")
    from safetensors.torch import load_file
    import torch

    a, b = load_file(str(trained.checkpoint / "model.safetensors")), load_file(str(second.checkpoint / "model.safetensors"))
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=1e-6)


def test_diffusion_checkpoint_predicts_a_finite_chunk_of_at_least_50(trained):
    policy = LeRobotPolicy.from_checkpoint(trained.out_dir)
    assert policy.method == "diffusion" and policy.policy_type == "diffusion"
    assert not policy.uses_env_state and policy.image_shape == SHAPE and policy.chunk_size == 56
    assert policy.name.startswith("diffusion (Diffusion Policy, ")
    policy.reset()
    chunk = policy.predict(RGB, X_T, E_T)
    assert chunk.shape == (56, 7) and chunk.shape[0] >= 50 and chunk.dtype == np.float64
    assert np.all(np.isfinite(chunk))
    policy.reset()  # re-seeded: the same chunk again
    np.testing.assert_array_equal(policy.predict(RGB, X_T, E_T), chunk)


def test_smolvla_without_local_weights_stops_with_one_line(dataset, tmp_path, monkeypatch):
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path / "empty-cache"))
    meta = LeRobotDatasetMetadata(REPO, root=dataset)
    with pytest.raises(FileNotFoundError) as info:
        make_config("smolvla", meta)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg == ("SmolVLA needs the pretrained VLM 'HuggingFaceTB/SmolVLM2-500M-Video-Instruct' in the "
                   f"local Hugging Face cache ({tmp_path / 'empty-cache'}); not found — copy it there to "
                   "train smolvla")
    with pytest.raises(FileNotFoundError, match="SmolVLA needs the pretrained VLM"):
        train(dataset, REPO, tmp_path / "out", method="smolvla", steps=1, progress=False)
    # a snapshot without weights is still missing
    snap = tmp_path / "empty-cache" / "models--HuggingFaceTB--SmolVLM2-500M-Video-Instruct" / "snapshots" / "abc"
    snap.mkdir(parents=True)
    (snap / "config.json").write_text("{}")
    assert find_local_model(SMOLVLA_VLM) is None
    (snap / "model.safetensors").write_bytes(b"")
    assert find_local_model(SMOLVLA_VLM) == snap

def test_smolvla_names_the_local_snapshot_and_leaves_the_environment_alone(dataset, tmp_path, monkeypatch):
    """With the VLM in the cache the config names its snapshot folder (so LeRobot reads the VLM from
    disk) and no environment variable is set or changed (HF_HUB_OFFLINE was once set for the process)."""
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    relative = "models--HuggingFaceTB--SmolVLM2-500M-Video-Instruct/snapshots/abc"
    for cache in (tmp_path / "cache", tmp_path / "other-cache"):
        (cache / relative).mkdir(parents=True)
        (cache / relative / "config.json").write_text("{}")
        (cache / relative / "model.safetensors").write_bytes(b"")
    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("HF_HUB_OFFLINE", raising=False)
    real_find_spec = importlib.util.find_spec  # transformers is only needed to build the policy
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: object() if name == "transformers" else real_find_spec(name, *a))
    meta = LeRobotDatasetMetadata(REPO, root=dataset)
    before = dict(os.environ)
    cfg = make_config("smolvla", meta)
    assert dict(os.environ) == before
    assert cfg.type == "smolvla" and method_of(cfg) == "smolvla"
    assert cfg.vlm_model_name == str(tmp_path / "cache" / relative)
    assert cfg.push_to_hub is False and set(cfg.input_features) == {IMAGE_KEY, STATE_KEY}
    cfg = make_config("smolvla", meta, cache_dir=tmp_path / "other-cache")
    assert cfg.vlm_model_name == str(tmp_path / "other-cache" / relative) and dict(os.environ) == before
