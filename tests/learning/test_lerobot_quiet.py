"""harvest-bt's commands and LeRobot's torchcodec warning (issue 17): what LeRobot prints alone, ours hide."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tiny_lerobot import REPO, make_dataset


def test_harvest_bt_commands_do_not_print_torchcodecs_loading_traceback(tmp_path):
    """LeRobot prints torchcodec's whole loading traceback whenever it opens a dataset here (no system
    FFmpeg for torchcodec; it falls back to PyAV). harvest-bt's own commands keep that logger quiet:
    a one-step train-policy opens the dataset as every training run does."""
    import os

    dataset = make_dataset(tmp_path / "a", episodes=1, frames=5)
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    plain = subprocess.run([sys.executable, "-c", "from lerobot.datasets import LeRobotDataset; "
                            f"LeRobotDataset({REPO!r}, root={str(dataset)!r})"], capture_output=True, text=True,
                           env=env, timeout=300)
    if "torchcodec" not in plain.stderr:
        pytest.skip("torchcodec loads on this machine: LeRobot prints nothing to hide")
    ours = subprocess.run([str(Path(sys.executable).with_name("harvest-bt")), "train-policy", "--dataset", str(dataset),
                           "--method", "hp-act", "--steps", "1", "--batch-size", "2", "--save-every", "1",
                           "--out", str(tmp_path / "run")], capture_output=True, text=True, env=env, timeout=600)
    assert ours.returncode == 0, ours.stderr[-1000:]
    assert "torchcodec" not in ours.stderr + ours.stdout
