"""The learned Detector driver: eq. (4)'s output contract, frames it cannot use, the profile's
``detector:`` entry, and the Detect leaf failing (not crashing) on a bad frame."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from harvest_bt.detection.model import build_model
from harvest_bt.detection.checkpoints import DetectorCheckpointError, save_detector
from harvest_bt.drivers.detectors import make_learned_detector, make_sim_detector
from harvest_bt.drivers.learned_detector import LearnedDetector
from harvest_bt.interfaces import FrameError
from harvest_bt.types import Detection, RGBDFrame
from tiny_detector import TINY


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    model = build_model(TINY).eval()
    model.roi_heads.score_thresh = 0.0  # an untrained net: keep whatever it finds
    return save_detector(model, TINY, tmp_path_factory.mktemp("ckpt") / "det")


def _frame(rgb, depth=None, stamp=1.5):
    if depth is None:
        depth = np.full(rgb.shape[:2], 0.5, np.float32)
    return RGBDFrame(rgb=rgb, depth=depth, K=np.eye(3), stamp=stamp)


def test_output_is_eq4s_detections(checkpoint):
    det = LearnedDetector(str(checkpoint), min_pixels=1)
    rgb = np.random.default_rng(0).integers(0, 256, (120, 160, 3), dtype=np.uint8)
    out = det.detect(_frame(rgb))
    assert isinstance(out, list)
    for d in out:
        assert isinstance(d, Detection) and d.mask.dtype == bool and d.mask.shape == (120, 160)
        assert d.u.shape == (2,) and np.all(np.isfinite(d.u)) and 0.0 <= d.confidence <= 1.0 and d.source_id is None
        assert d.mask.sum() >= 1
    assert [d.confidence for d in out] == sorted((d.confidence for d in out), reverse=True)
    assert "learned" in det.name and TINY.backbone in det.name
    # one network per checkpoint, shared by the drivers made from it
    assert LearnedDetector(str(checkpoint)).model is det.model


@pytest.mark.parametrize("rgb, depth, message", [
    (np.zeros((48, 64, 3), np.float32), None, "float32, the detector needs uint8"),
    (np.zeros((48, 64), np.uint8), None, "needs H×W×3"),
    (np.zeros((48, 64, 4), np.uint8), None, "needs H×W×3"),
    (np.zeros((8, 64, 3), np.uint8), None, "smaller than 32 px"),
    (np.zeros((48, 64, 3), np.uint8), np.zeros((24, 32), np.float32), "does not match the image"),
])
def test_frames_it_cannot_use_are_frame_errors_naming_the_frame(checkpoint, rgb, depth, message):
    det = LearnedDetector(str(checkpoint))
    with pytest.raises(FrameError) as err:
        det.detect(_frame(rgb, depth if depth is not None else np.zeros(rgb.shape[:2], np.float32)))
    assert message in str(err.value) and "t=1.500 s" in str(err.value)


def test_empty_image_and_depth_without_values(checkpoint):
    det = LearnedDetector(str(checkpoint))
    assert det.detect(_frame(np.zeros((0, 0, 3), np.uint8), np.zeros((0, 0), np.float32))) == []
    rgb = np.random.default_rng(1).integers(0, 256, (64, 80, 3), dtype=np.uint8)
    for depth in (np.full((64, 80), np.nan, np.float32), np.zeros((64, 80), np.float32)):
        assert isinstance(det.detect(_frame(rgb, depth)), list)  # detection does not need depth


def test_profile_entries(checkpoint):
    assert isinstance(make_learned_detector({"type": "learned", "checkpoint": str(checkpoint)}), LearnedDetector)
    with pytest.raises(ValueError, match=r"learned detector: .*unknown key 'checkpiont' \(did you mean 'checkpoint'\?\)"):
        make_learned_detector({"type": "learned", "checkpiont": "x"})
    with pytest.raises(ValueError, match=r"mask_threshold = 1.5 is above the maximum 1.0"):
        make_learned_detector({"type": "learned", "checkpoint": str(checkpoint), "mask_threshold": 1.5})
    with pytest.raises(ValueError, match="unknown detector type 'yolo'"):
        make_sim_detector({"type": "yolo"}, None, None, 0)
    with pytest.raises(ValueError, match=r"ground_truth detector: .*unknown key 'pixel_nosie'"):
        make_sim_detector({"type": "ground_truth", "pixel_nosie": 1.0}, None, None, 0)
    with pytest.raises(DetectorCheckpointError, match="detector checkpoint not found"):
        make_learned_detector({"type": "learned", "checkpoint": "/no/such/dir"})

