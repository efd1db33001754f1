"""eval-detector's figures on hand-made cases: a model that predicts the annotations exactly, one
that is off by a known number of pixels, one that misses a fruit; the report files."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from harvest_bt.learning.detection.coco import load_coco
from harvest_bt.learning.detection.metrics import evaluate_detector, match
from harvest_bt.learning.detection.report import write_report
from harvest_bt.types import Detection
from tiny_detector import H, W, write_dataset


class AnswerModel:
    """Stands in for the network: returns each image's annotations (as torchvision would), with the
    keypoint shifted by ``shift`` px and fruits listed in ``drop`` left out; scores 0.9, the second 0.4."""

    def __init__(self, data, shift=(0.0, 0.0), drop=()):
        self.by_size = {}
        self.data, self.shift, self.drop, self.calls = data, np.asarray(shift), set(drop), 0

    def __call__(self, images):
        image = self.data.images[self.calls]
        self.calls += 1
        masks, kps, scores = [], [], []
        for j, ann in enumerate(image.annotations):
            if j in self.drop:
                continue
            masks.append(torch.from_numpy(ann.mask(H, W).astype(np.float32))[None])
            u, v, _ = ann.keypoint if ann.keypoint[2] else (30.0, 30.0, 0)
            kps.append([[u + 0.5 + self.shift[0], v + 0.5 + self.shift[1], 1.0]])
            scores.append(0.9 if j == 0 else 0.4)
        n = len(masks)
        return [{"masks": torch.stack(masks) if n else torch.zeros(0, 1, H, W), "keypoints": torch.tensor(kps).reshape(n, 1, 3),
                 "scores": torch.tensor(scores), "boxes": torch.zeros(n, 4), "labels": torch.ones(n, dtype=torch.int64)}]


@pytest.fixture
def data(tmp_path):
    return load_coco(write_dataset(tmp_path, n_images=3))


def test_a_perfect_model_scores_full_marks(data):
    ev, _ = evaluate_detector(AnswerModel(data), data, c_min=0.3)
    s = ev.summary()
    assert s["mask_ap"] == pytest.approx(1.0) and s["mask_ap50"] == pytest.approx(1.0)
    assert s["hp_error_px_median"] == pytest.approx(0.0, abs=1e-9) and s["recall_at_c_min"] == 1.0
    assert s["precision_at_c_min"] == 1.0 and s["fruits"] == 6
    assert s["hp_error_px_n"] == 5  # the unlabelled (outside) harvest point has no error
    # eq. (5) rounds the point to its pixel: up to 0.71 px at 0.5 m with f = 60 px, 5.9 mm
    visible = [f for f in ev.fruits if f.phi is not None and f.phi < 0.25]
    assert len(visible) == 3 and all(f.mm_error < 5.9 for f in visible)
    bins = {tuple(b["phi"]): b["n"] for b in s["phi_bins"]}
    assert bins[(0.0, 0.25)] == 3 and bins[(0.5, 0.75)] == 3 and s["phi_at_least_0.5"]["n"] == 3


def test_pixel_and_millimetre_errors_of_a_shifted_keypoint(data):
    ev, _ = evaluate_detector(AnswerModel(data, shift=(3.0, 4.0)), data, c_min=0.3)
    s = ev.summary()
    assert s["hp_error_px_median"] == pytest.approx(5.0)
    # the visible points: eq. (5) keeps the shifted pixel (same depth on the disc), so the 3-D error
    # is 5 px at 0.5 m with f = 60 px: 5 · 0.5 / 60 m ≈ 41.7 mm
    visible = [f for f in ev.fruits if f.phi is not None and f.phi < 0.25]
    assert all(f.mm_error == pytest.approx(5 * 0.5 / 60 * 1000, abs=5.9) for f in visible)
    # a hidden point off the disc is moved into the mask by eq. (5): its 3-D error is the method's
    hidden = [f for f in ev.fruits if f.phi is not None and f.phi > 0.5 and f.mm_error is not None]
    assert hidden and all(f.kept_3d for f in hidden)


def test_recall_counts_misses_and_the_confidence_floor(data):
    ev, _ = evaluate_detector(AnswerModel(data, drop={0}), data, c_min=0.5)
    s = ev.summary()
    assert s["recall_at_c_min"] == 0.0  # the first fruit is missed, the second scores 0.4 < c_min
    ev, _ = evaluate_detector(AnswerModel(data, drop={0}), data, c_min=0.3)
    assert ev.summary()["recall_at_c_min"] == pytest.approx(0.5) and ev.summary()["mask_ap"] < 1.0


def test_matching_is_greedy_by_score_at_iou_half():
    a = np.zeros((4, 4), bool)
    a[:2] = True
    b = np.zeros((4, 4), bool)
    b[2:] = True
    half = np.zeros((4, 4), bool)
    half[:1] = True                   # IoU 0.5 with a
    dets = [Detection(mask=half, u=np.zeros(2), confidence=0.3), Detection(mask=a, u=np.zeros(2), confidence=0.9),
            Detection(mask=b, u=np.zeros(2), confidence=0.1)]
    assert match([a, b], dets) == {0: 1, 1: 2}
    assert match([a], dets[:1]) == {0: 0}
    assert match([], dets) == {} and match([a], []) == {}


def test_report_files(tmp_path, data):
    ev, predictions = evaluate_detector(AnswerModel(data), data, keep_predictions=True)
    paths = write_report(tmp_path / "out", ev.summary(), "test", predictions, figure_frames=2)
    assert [p.name for p in paths] == ["detector_eval.json", "detector_eval.md", "predictions.png"]
    assert json.loads(paths[0].read_text())["mask_ap50"] == pytest.approx(1.0)
    assert "| φ |" in paths[1].read_text()
    import cv2

    figure = cv2.imread(str(paths[2]))
    assert figure is not None and figure.shape[1] > W
