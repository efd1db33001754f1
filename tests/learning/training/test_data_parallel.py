"""Data-parallel training through accelerate (issue 18): two processes on the CPU (gloo), launched by
``torchrun`` — what ``accelerate launch --multi_gpu`` starts on several GPUs. One summary line, one set
of checkpoints, written by the main process; a single process's run resumes from them."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from harvest_bt.learning.training.train import train
from tiny_lerobot import REPO, make_dataset

pytestmark = pytest.mark.slow
BIN = Path(sys.executable).parent


def test_two_processes_train_one_run(tmp_path):
    dataset = make_dataset(tmp_path / "ds", episodes=2, frames=12)
    out = tmp_path / "run"
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}
    result = subprocess.run([str(BIN / "torchrun"), "--nproc_per_node", "2", str(BIN / "harvest-bt"), "train-policy", "--dataset", str(dataset), "--out", str(out), "--steps", "2",
                             "--batch-size", "2", "--save-every", "2", "--device", "cpu"],
                            capture_output=True, text=True, env=env, timeout=900)
    assert result.returncode == 0, result.stderr[-3000:]
    summaries = [line for line in result.stdout.splitlines() if line.startswith("hp-act on")]
    assert len(summaries) == 1 and "2 processes" in summaries[0], result.stdout[-2000:]
    assert (out / "checkpoints" / "000002" / "pretrained_model" / "model.safetensors").is_file()
    log = [json.loads(line) for line in (out / "train_log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in log] == [2]  # one writer, not two
    again = train(dataset, REPO, out, steps=3, batch_size=2, save_every=1, log_every=1, progress=False,
                  resume=True, device="cpu")
    assert again.start_step == 2 and again.step == 3 and again.processes == 1
