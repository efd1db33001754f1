"""The policy driver (harvest_bt.policy.lerobot): a checkpoint, named as a training run, a step
folder or its ``pretrained_model`` folder, behind the ``Policy`` protocol; one-line errors.

The checkpoint is the shipped hp-act laid out as a training run's (``OUT/checkpoints/000010``,
``last`` pointing to it): no training here (tests/learning/training trains its own).
"""

from __future__ import annotations

import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from harvest_bt.policy.checkpoints import shipped_checkpoint
from harvest_bt.policy.features import DEFAULT_IMAGE_SHAPE, IMAGE_KEY, downscale
from harvest_bt.policy.lerobot import LeRobotPolicy

from tiny_lerobot import E_T, RGB, X_T


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> SimpleNamespace:
    """A training run's folder holding the shipped checkpoint as its last (and only) step."""
    out = tmp_path_factory.mktemp("run")
    step = out / "checkpoints" / "000010"
    shutil.copytree(shipped_checkpoint("hp-act"), step / "pretrained_model")
    (out / "checkpoints" / "last").symlink_to("000010")
    return SimpleNamespace(out_dir=out, checkpoint=(step / "pretrained_model").resolve())


def test_lerobot_policy_predicts_a_full_chunk_from_a_full_resolution_frame(run):
    from harvest_bt.interfaces import Policy

    policy = LeRobotPolicy.from_checkpoint(run.out_dir)  # the run dir: its checkpoints/last
    assert isinstance(policy, Policy)
    assert policy.name == f"hp-act (ACT, {run.checkpoint}, cpu)"
    assert policy.image_shape == DEFAULT_IMAGE_SHAPE and policy.uses_env_state and policy.chunk_size == 100
    assert policy.action_frame == "chunk" and not policy.uses_masks
    policy.reset()
    chunk = policy.predict(RGB, X_T, E_T)
    assert chunk.shape == (100, 7) and chunk.dtype == np.float64 and np.all(np.isfinite(chunk))
    np.testing.assert_array_equal(chunk, policy.predict(RGB, X_T, E_T))  # eval mode: deterministic
    # e_t is an input: a different harvest point changes the chunk; v = 0 (held target) stays sane
    assert not np.allclose(chunk, policy.predict(RGB, X_T, E_T * np.r_[-1, -1, -1, -1, -1, -1, 1, 1]))
    held = policy.predict(RGB, X_T, np.r_[E_T[:6], 0.0, 0.5])
    assert np.all(np.isfinite(held)) and np.abs(held).max() < 100
    obs = policy.observation(RGB, X_T, E_T)
    assert obs[IMAGE_KEY].shape == (1, 3, *DEFAULT_IMAGE_SHAPE) and obs[IMAGE_KEY].max() <= 1.0
    np.testing.assert_array_equal((obs[IMAGE_KEY][0].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8),
                                  downscale(RGB, DEFAULT_IMAGE_SHAPE))
    # a step directory, the pretrained_model directory and the shipped name load the same policy
    for path in (run.checkpoint.parent, run.checkpoint, "shipped:hp-act"):
        np.testing.assert_array_equal(LeRobotPolicy.from_checkpoint(path).predict(RGB, X_T, E_T), chunk)


def test_lerobot_policy_errors_are_one_line(run, tmp_path: Path):
    with pytest.raises(FileNotFoundError, match="not found"):
        LeRobotPolicy.from_checkpoint(tmp_path / "missing")
    with pytest.raises(FileNotFoundError, match="no LeRobot policy checkpoint"):
        LeRobotPolicy.from_checkpoint(tmp_path)
    bare = tmp_path / "bare"
    shutil.copytree(run.checkpoint, bare)
    (bare / "policy_preprocessor.json").unlink()
    with pytest.raises(FileNotFoundError, match="policy_preprocessor.json") as info:
        LeRobotPolicy.from_checkpoint(bare)
    assert "\n" not in str(info.value)
    (bare / "model.safetensors").unlink()
    with pytest.raises(FileNotFoundError, match="has config.json but no model.safetensors"):
        LeRobotPolicy.from_checkpoint(bare)
    policy = LeRobotPolicy.from_checkpoint(run.checkpoint)
    with pytest.raises(ValueError, match="x_t must have 7"):
        policy.predict(RGB, np.zeros(6), E_T)
    with pytest.raises(ValueError, match="e_t must have 8"):
        policy.predict(RGB, X_T, np.zeros(7))
    with pytest.raises(ValueError, match="H×W×3"):
        policy.predict(RGB[..., 0], X_T, E_T)
