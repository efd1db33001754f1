"""LeRobot's own trainer in the project's environment (the ``lerobot[training]`` extra): ``lerobot-train``
trains on a dataset harvest-bt wrote, and ``lerobot-train --resume`` continues a harvest-bt run (its
checkpoints keep LeRobot's own optimiser param groups, docs/design.md §8.2)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from harvest_bt.learning.training.train import train
from tiny_lerobot import REPO, TINY, make_dataset

pytestmark = pytest.mark.slow
LEROBOT_TRAIN = Path(sys.executable).with_name("lerobot-train")


def _lerobot_train(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "WANDB_MODE": "disabled", "HF_HUB_OFFLINE": "1"}
    return subprocess.run([str(LEROBOT_TRAIN), *args, "--wandb.enable=false", "--num_workers=0"], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


def test_lerobot_train_runs_on_a_project_dataset_and_resumes_a_project_run(tmp_path):
    dataset = make_dataset(tmp_path / "ds")
    tiny = [f"--policy.{k}={v}" for k, v in TINY.items()]
    fresh = _lerobot_train(f"--dataset.repo_id={REPO}", f"--dataset.root={dataset}", "--policy.type=act",
                           "--policy.push_to_hub=false", "--policy.device=cpu",
                           "--policy.pretrained_backbone_weights=null", *tiny, "--batch_size=4", "--steps=2",
                           "--save_freq=2", f"--output_dir={tmp_path / 'fresh'}", cwd=tmp_path)
    assert fresh.returncode == 0, fresh.stderr[-2000:]
    assert (tmp_path / "fresh" / "checkpoints" / "000002" / "pretrained_model" / "model.safetensors").is_file()

    run = tmp_path / "run"  # a step-frame run: lerobot-train trains on the dataset's per-step actions too
    train(dataset, REPO, run, steps=2, batch_size=4, save_every=2, log_every=1, progress=False,
          action_frame="step", **TINY)
    config = run / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
    resumed = _lerobot_train(f"--config_path={config}", "--resume=true", "--steps=4", "--save_freq=2", cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    step = json.loads((run / "checkpoints" / "000004" / "training_state" / "training_step.json").read_text())
    assert step["step"] == 4
    # and harvest-bt resumes from lerobot-train's checkpoint in turn
    again = train(dataset, REPO, run, steps=6, batch_size=4, save_every=2, log_every=1, progress=False,
                  resume=True, action_frame="step", **TINY)
    assert again.start_step == 4 and again.step == 6
