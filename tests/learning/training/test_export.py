"""The compact export (harvest_bt.learning.training.export, ``harvest-bt export-policy``): fp16
weights, loads and predicts like the original."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from harvest_bt.learning.training.export import export_compact
from harvest_bt.policy.lerobot import LeRobotPolicy

from tiny_lerobot import E_T, REPO, RGB, TINY, X_T, make_dataset


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """hp-act, 2 steps on a small tiny dataset (a TrainReport)."""
    from harvest_bt.learning.training.train import train

    root = make_dataset(tmp_path_factory.mktemp("export") / "ds", episodes=2, frames=20)
    return train(root, REPO, tmp_path_factory.mktemp("export") / "run", steps=2, batch_size=4, save_every=2,
                 progress=False, **TINY)


def test_compact_export_loads_and_predicts_like_the_original(trained, tmp_path):
    from lerobot.policies.act.modeling_act import ACTPolicy

    out = export_compact(trained.out_dir, tmp_path / "compact")
    full, small = trained.checkpoint / "model.safetensors", out / "model.safetensors"
    assert small.stat().st_size < 0.55 * full.stat().st_size
    assert not (out / "train_config.json").exists() and (out / "policy_preprocessor.json").is_file()
    assert json.loads((out / "config.json").read_text())["pretrained_path"] is None
    from safetensors.torch import load_file

    assert {t.dtype for t in load_file(str(small)).values() if t.is_floating_point()} == {torch.float16}
    policy = ACTPolicy.from_pretrained(out)
    assert all(p.dtype == torch.float32 for p in policy.parameters())
    original = LeRobotPolicy.from_checkpoint(trained.checkpoint).predict(RGB, X_T, E_T)
    compact = LeRobotPolicy.from_checkpoint(out).predict(RGB, X_T, E_T)
    scale = np.abs(original).max() + 1e-3
    np.testing.assert_allclose(compact, original, atol=1e-2 * scale, rtol=1e-2)
    with pytest.raises(ValueError, match="other than"):
        export_compact(out, out)


def test_export_policy_command(trained, tmp_path, capsys):
    from harvest_bt.cli import main

    assert main(["export-policy", str(trained.out_dir), "--out", str(tmp_path / "ship")]) == 0
    assert "float16 weights" in capsys.readouterr().out
    assert (tmp_path / "ship" / "config.json").is_file() and (tmp_path / "ship" / "model.safetensors").is_file()
    assert main(["export-policy", str(tmp_path / "nothing"), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "checkpoint not found" in err
