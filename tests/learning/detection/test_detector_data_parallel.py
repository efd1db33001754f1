"""Data-parallel detector training (issue 18): two processes on the CPU (gloo) under ``torchrun``, what
``train-detector --gpus 2`` launches through accelerate on two GPUs. One summary line and one set of
checkpoints from the main process; a resume on another process count is refused in one line."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from harvest_bt.learning.detection.train import TrainOptions, train_detector
from tiny_detector import write_dataset

pytestmark = pytest.mark.slow
BIN = Path(sys.executable).parent


def test_two_processes_train_one_run(tmp_path):
    train = write_dataset(tmp_path / "train", n_images=4)
    out = tmp_path / "run"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    result = subprocess.run([str(BIN / "torchrun"), "--nproc_per_node", "2", str(BIN / "harvest-bt"), "train-detector",
                             "--coco", str(train), "--out", str(out), "--input-size", "80x60", "--steps", "2",
                             "--batch-size", "1", "--save-every", "1", "--warmup", "1", "--device", "cpu"],
                            capture_output=True, text=True, env=env, timeout=900)
    assert result.returncode == 0, result.stderr[-3000:]
    summaries = [line for line in result.stdout.splitlines() if line.startswith("train-detector on")]
    assert len(summaries) == 1 and "2 processes" in summaries[0] and "step 2/2" in summaries[0], result.stdout[-2000:]
    log = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in log if "loss" in r] == [2]  # one writer, not two
    assert [r["processes"] for r in log if r.get("event") == "session"] == [2]
    assert (out / "model" / "detector.json").is_file() and (out / "best" / "detector.json").is_file()
    with pytest.raises(ValueError, match="trained on 2 data-parallel process"):
        train_detector(train, None, out, None, TrainOptions(steps=3, batch_size=1, warmup=1, save_every=1), resume=True,
                       progress=False)
