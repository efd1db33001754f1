"""The look-only profile: a D405 recording made here, the learned detector, no arm; `harvest-bt run
look` writes an overlay per frame and ends cleanly with the recording."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
import yaml

pytest.importorskip("pyrealsense2", reason="pyrealsense2 cannot be imported (is libusb-1.0-0 installed?)")

from harvest_bt.cli import main  # noqa: E402
from harvest_bt.detection.checkpoints import save_detector  # noqa: E402
from harvest_bt.detection.model import DetectorConfig, build_model  # noqa: E402
from harvest_bt.drivers.look_profile import FixedMount, build, mount_pose  # noqa: E402
from software_d405 import H, W, depth_units_image, record  # noqa: E402
from tiny_detector import TINY  # noqa: E402

N = 3


def _orange_scene(n: int) -> np.ndarray:
    rgb = np.zeros((H, W, 3), np.uint8)
    rgb[:] = (40, 110, 40)
    vs, us = np.mgrid[0:H, 0:W]
    rgb[(us - 200 - 20 * n) ** 2 + (vs - 240) ** 2 < 60 ** 2] = (235, 125, 20)
    return rgb


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("look")
    bag = record(root / "scene.db3", colour=_orange_scene, depth=depth_units_image(), n_frames=N)
    torch.manual_seed(0)
    config = DetectorConfig(**{**TINY.__dict__, "score_threshold": 0.0})
    checkpoint = save_detector(build_model(config).eval(), config, root / "detector")
    profile = root / "look.yaml"
    profile.write_text(yaml.safe_dump({
        "description": "look-only test", "backend": "harvest_bt.drivers.look_profile:build", "params": {},
        "config": {"camera": {"bag": str(bag), "timeout_ms": 300},
                   "detector": {"type": "learned", "checkpoint": str(checkpoint), "min_pixels": 1},
                   "mount": {"position": [0.0, 0.0, 0.8], "rpy": [0.0, 0.0, 0.0]}}}))
    return profile, checkpoint


def test_run_look_writes_an_overlay_per_frame(setup, tmp_path, capsys):
    profile, _ = setup
    out = tmp_path / "look"
    assert main(["run", "look", "--profile", str(profile), "--out", str(out), "--set", "lost_frames=2"]) == 0
    text = capsys.readouterr().out
    assert "policy: none" in text and "detector: learned" in text
    frames = sorted((out / "overlays").glob("frame_*.png"))
    assert len(frames) == N
    summary = json.loads((out / "summary.json").read_text())
    assert summary["end_reason"].startswith("stopped: lost frame") and summary["status"] == "SUCCESS"
    assert "arm" not in summary["drivers"] and not (out / "trace.npz").exists()


def test_the_mount_and_what_cannot_move(setup):
    assert np.allclose(mount_pose(None), np.eye(4))
    T = mount_pose({"position": [1, 2, 3], "rpy": [0, 0, np.pi / 2]})
    assert np.allclose(T[:3, 3], [1, 2, 3]) and np.allclose(T[:3, 0], [0, 1, 0], atol=1e-12)
    with pytest.raises(ValueError, match="mount position must be three finite numbers"):
        mount_pose({"position": [0, 0]})
    mount = FixedMount(T)
    assert np.allclose(mount.camera_pose(), T) and np.allclose(mount.ee_pose(), T)
    with pytest.raises(RuntimeError, match="no arm"):
        mount.execute_action(np.zeros(7))
    mount.stop()
    _, checkpoint = setup
    with pytest.raises(ValueError, match=r"config.camera: unknown key 'bagg' \(did you mean 'bag'\?\)"):
        build({"camera": {"bagg": "x"}, "detector": {"type": "learned", "checkpoint": str(checkpoint)}})
    with pytest.raises(ValueError, match=r"config.detector.type = 'ground_truth' is not one of 'learned'"):
        build({"detector": {"type": "ground_truth"}})
    with pytest.raises(ValueError, match="config: unknown key 'arm'"):
        build({"arm": {}})
