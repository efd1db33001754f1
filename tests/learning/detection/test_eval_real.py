"""eval-detector on real photographs with known boxes (tests/data/real_apple: two 640×640 orchard
crops, 9 boxes, 2 of them slivers, 4 cut by the crop): stand-in detectors whose answers are set by
hand, letterboxed into the 640×480 camera frame, and the figures they must give; the overlays; the
command end to end on a tiny network."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from harvest_bt.cli import main
from harvest_bt.learning.detection.coco import load_coco
from harvest_bt.learning.detection.fitting import Fit
from harvest_bt.learning.detection.labelled import CountingRules
from harvest_bt.learning.detection.metrics import evaluate_detector
from harvest_bt.learning.detection.report import FOUND, MISSED, OverlayWriter

REAL = Path(__file__).resolve().parents[2] / "data" / "real_apple"
FRAME = (640, 480)
#: letterboxing 640×640 into 640×480: scale 0.75, centred 80 px from the left
SCALE, OFFSET = 0.75, (80.0, 0.0)


@pytest.fixture
def apples():
    return load_coco(REAL / "coco.json", REAL / "images", allow_missing_keypoints=True)


class BoxModel:
    """Stands in for the network on letterboxed frames: per frame (in order) it answers with boxes
    given in the photo's pixels — by default every labelled box, score 0.9 — mapped into the frame
    (box-filled masks, the box centre as keypoint), as torchvision would."""

    def __init__(self, data, answers=None):
        self.data, self.answers, self.calls = data, answers, 0

    def __call__(self, images):
        image = self.data.images[self.calls]
        self.calls += 1
        answers = (self.answers or {}).get(image.id)
        if answers is None:
            answers = [(a.box(image.height, image.width), 0.9) for a in image.annotations]
        h, w = images[0].shape[1:]
        boxes, masks, scores = [], [], []
        for (x, y, bw, bh), score in answers:
            box = [x * SCALE + OFFSET[0], y * SCALE + OFFSET[1], (x + bw) * SCALE + OFFSET[0], (y + bh) * SCALE + OFFSET[1]]
            mask = torch.zeros(1, h, w)
            mask[0, int(round(box[1])):int(round(box[3])), int(round(box[0])):int(round(box[2]))] = 1.0
            boxes.append(box)
            masks.append(mask)
            scores.append(score)
        n = len(boxes)
        boxes_t = torch.tensor(boxes, dtype=torch.float32).reshape(n, 4)
        centres = torch.stack([(boxes_t[:, 0] + boxes_t[:, 2]) / 2, (boxes_t[:, 1] + boxes_t[:, 3]) / 2,
                               torch.ones(n)], dim=-1)[:, None]
        return [{"boxes": boxes_t, "masks": torch.stack(masks) if n else torch.zeros(0, 1, h, w),
                 "keypoints": centres, "scores": torch.tensor(scores), "labels": torch.ones(n, dtype=torch.int64)}]


def _evaluate(data, model, **kwargs):
    return evaluate_detector(model, data, c_min=0.5, fit=Fit("letterbox", FRAME), **kwargs)


def test_boxes_found_exactly_score_full_marks_and_slivers_are_ignored(apples):
    ev, _ = _evaluate(apples, BoxModel(apples))
    s = ev.summary()
    assert s["images"] == 2 and s["fruits"] == 7 and s["ignored"] == {"sliver": 2}
    assert s["box_ap"] == pytest.approx(1.0) and s["box_ap50"] == pytest.approx(1.0)
    assert s["recall_at_c_min"] == 1.0 and s["precision_at_c_min"] == 1.0  # the slivers' answers count neither way
    assert s["mask_ap"] is None and s["hp_error_px_n"] == 0  # boxes only: no mask or harvest-point figure
    assert s["fit"] == {"mode": "letterbox", "frame": [640, 480]}


def test_a_false_alarm_above_two_hits_gives_the_hand_computed_ap(apples):
    """Frame 36 alone: 3 counted apples; answers: a false alarm (0.95), two apples (0.9, 0.8).
    Recall steps 0, 1/3, 2/3 with precision 0, 1/2, 2/3: COCO's 101-point interpolated precision is
    2/3 for the 67 recall points ≤ 2/3 and 0 above, AP50 = 67 · (2/3) / 101 — and the same AP over
    every IoU threshold, the boxes being exact."""
    data = load_coco(REAL / "coco.json", REAL / "images", allow_missing_keypoints=True)
    data.images[:] = [im for im in data.images if im.id == 36]
    a = [ann.box(640, 640) for ann in data.images[0].annotations]
    answers = {36: [([500.0, 40.0, 50.0, 50.0], 0.95), (a[0], 0.9), (a[1], 0.8)]}
    s = _evaluate(data, BoxModel(data, answers))[0].summary()
    assert s["fruits"] == 3 and s["ignored"] == {"sliver": 1}
    assert s["box_ap50"] == pytest.approx(67 * (2 / 3) / 101) and s["box_ap"] == pytest.approx(67 * (2 / 3) / 101)
    assert s["recall_at_c_min"] == pytest.approx(2 / 3) and s["precision_at_c_min"] == pytest.approx(2 / 3)
    # sizes in the camera frame: √(w·h)·0.75 = 36.7, 36.8, 50.8 px — all three in [32, 64)
    bins = [b["n"] for b in s["size_bins"]]
    assert bins == [0, 0, 3, 0, 0]
    assert s["size_bins"][2]["predictions_at_c_min"] == 3


def test_counting_rules_small_and_truncated(apples):
    # shorter side · 0.75 < 40 px ⇔ shorter side < 53.3 px: 3 apples of frame 28, 2 of frame 36
    s = _evaluate(apples, BoxModel(apples), rules=CountingRules(min_size=40))[0].summary()
    assert s["ignored"] == {"sliver": 2, "small": 5} and s["fruits"] == 2
    s = _evaluate(apples, BoxModel(apples), rules=CountingRules(ignore_truncated=True))[0].summary()
    assert s["ignored"] == {"sliver": 2, "truncated": 3} and s["fruits"] == 4
    assert s["box_ap50"] == pytest.approx(1.0)


def test_a_missed_apple_is_missed_at_every_threshold(apples):
    frame28 = apples.images[0]
    kept = [(ann.box(640, 640), 0.9) for k, ann in enumerate(frame28.annotations) if k != 3]
    s = _evaluate(apples, BoxModel(apples, {frame28.id: kept}))[0].summary()
    assert s["recall_at_c_min"] == pytest.approx(6 / 7) and s["precision_at_c_min"] == 1.0
    assert s["box_ap50"] == pytest.approx(86 / 101)  # precision 1 on the 86 recall points ≤ 6/7


def test_overlays_colour_labels_by_what_the_matching_made_of_them(tmp_path, apples):
    import cv2

    frame36 = apples.images[1]
    answers = {frame36.id: [(frame36.annotations[0].box(640, 640), 0.9)]}
    writer = OverlayWriter(tmp_path, c_min=0.5)
    _evaluate(apples, BoxModel(apples, answers), on_frame=writer)
    assert writer.written == 2 and sorted(p.name for p in (tmp_path / "overlays").iterdir()) == [
        "DSC_1107_17kv4r33k_12.jpg", "DSC_1115_17kv8r2k_11.jpg"]
    overlay = cv2.imread(str(tmp_path / "overlays" / "DSC_1115_17kv8r2k_11.jpg")).astype(int)
    assert overlay.shape == (640, 640, 3)  # drawn on the photo, in its own pixels

    def colour_on_left_edge(box):
        x, y, w, h = box
        return overlay[int(y + h / 2), int(round(x)) + 1]

    found, missed = (colour_on_left_edge(frame36.annotations[k].box(640, 640)) for k in (0, 1))
    assert np.abs(found - FOUND).max() < 60 and np.abs(missed - MISSED).max() < 60


def _tiny_checkpoint(folder: Path) -> Path:
    from harvest_bt.detection.checkpoints import save_detector
    from harvest_bt.detection.model import DetectorConfig, build_model

    config = DetectorConfig(backbone="mobilenet_v3_large_fpn", min_size=240, max_size=320)
    torch.manual_seed(0)
    return save_detector(build_model(config).eval(), config, folder)


def test_the_command_on_real_frames_writes_every_file(tmp_path, capsys):
    checkpoint = _tiny_checkpoint(tmp_path / "ckpt")
    split = tmp_path / "split.json"
    split.write_text(json.dumps({"group_pattern": r"^(DSC_\d+)_", "splits": {"val": ["DSC_1115"], "test": ["DSC_1107"]}}))
    out = tmp_path / "ev"
    assert main(["eval-detector", str(checkpoint), "--coco", str(REAL / "coco.json"), "--images", str(REAL / "images"), "--split", f"{split}:val",
                 "--out", str(out), "--min-size", "16", "--figure-frames", "1"]) == 0
    printed = capsys.readouterr().out
    assert "| box AP | box AP50 |" in printed and "overlays" in printed
    summary = json.loads((out / "detector_eval.json").read_text())
    assert summary["images"] == 1 and summary["split"] == f"{split}:val"
    # letterboxed into 320×240 (scale 0.375) the shorter sides are 15.7, 16.2 and 22.5 px: one under 16
    assert summary["fruits"] == 2 and summary["ignored"] == {"sliver": 1, "small": 1}
    assert summary["fit"] == {"mode": "letterbox", "frame": [320, 240]}  # the network's input size
    assert [p.name for p in (out / "overlays").iterdir()] == ["DSC_1115_17kv8r2k_11.jpg"]
    results = json.loads((out / "predictions.json").read_text())
    assert all(set(r) == {"image_id", "category_id", "bbox", "score", "keypoints", "segmentation"} for r in results)
    if results:  # pycocotools takes them as results
        from pycocotools.coco import COCO

        gt = COCO(str(REAL / "coco.json"))
        assert len(gt.loadRes(results).getAnnIds()) == len(results)
    assert "| size (px" in (out / "detector_eval.md").read_text()


@pytest.mark.parametrize("options, needle", [
    (["--split", "nocolon"], "FILE:NAME"),
    (["--frame", "480x640"], "--frame"),
    (["--min-size", "-1"], "--min-size"),
    (["--tile-overlap", "1.5", "--fit", "tiles"], "overlap"),
    (["--split", "{split}:train"], "no split 'train'"),
])
def test_bad_options_are_one_line(tmp_path, capsys, options, needle):
    checkpoint = _tiny_checkpoint(tmp_path / "ckpt")
    split = tmp_path / "split.json"
    split.write_text(json.dumps({"group_pattern": r"^(DSC_\d+)_", "splits": {"val": ["DSC_1115", "DSC_1107"]}}))
    options = [o.replace("{split}", str(split)) for o in options]
    assert main(["eval-detector", str(checkpoint), "--coco", str(REAL / "coco.json"), "--images", str(REAL / "images"), "--out", str(tmp_path / "o"),
                 *options]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and needle in err, err
