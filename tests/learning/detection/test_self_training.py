"""Self-training (self_training.py): pseudo-labels from a stand-in detector on the two real fixture
photos (which detections become labels, box-only, read back as COCO), the rounds' teacher chain
and resume, with a stand-in trainer."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from harvest_bt.learning.detection.coco import CocoError, load_coco
from harvest_bt.learning.detection.fitting import Fit
from harvest_bt.learning.detection.self_training import (SelfTrainOptions, photos_to_label, pseudo_label,
                                                         self_train)
from harvest_bt.learning.detection.splits import load_split

REAL = Path(__file__).resolve().parents[2] / "data" / "real_apple"


class ScoredBoxes:
    """Stands in for the network: on every frame two boxes (frame pixels), scores 0.9 and 0.4."""

    def __call__(self, images):
        h, w = images[0].shape[1:]
        boxes = torch.tensor([[100.0, 100.0, 140.0, 150.0], [300.0, 200.0, 330.0, 230.0]])
        masks = torch.zeros(2, 1, h, w)
        masks[0, 0, 100:150, 100:140] = 1
        masks[1, 0, 200:230, 300:330] = 1
        return [{"boxes": boxes, "masks": masks, "keypoints": torch.tensor([[[120.0, 110.0, 1.0]], [[315.0, 205.0, 1.0]]]),
                 "scores": torch.tensor([0.9, 0.4]), "labels": torch.ones(2, dtype=torch.int64)}]


def test_confident_detections_become_box_only_labels(tmp_path):
    photos = photos_to_label(REAL / "images")
    path = tmp_path / "pseudo.json"
    counts = pseudo_label(ScoredBoxes(), photos, REAL / "images", Fit("letterbox", (640, 480)),
                          SelfTrainOptions(keep_score=0.5), path, teacher="stand-in", progress=False)
    assert counts == {"photos": 2, "frames": 2, "fruits": 2, "unreadable": 0}
    data = load_coco(path, REAL / "images", allow_missing_keypoints=True)
    assert data.box_only == 2 and all(not a.has_mask and a.keypoint is None for im in data.images for a in im.annotations)
    # frame box (100, 100)-(140, 150) letterboxed at scale 0.75, 80 px from the left → photo (26.67, 133.33)-(80, 200)
    box = data.images[0].annotations[0].box(640, 640)
    assert box == pytest.approx([26.67, 133.33, 53.33, 66.67], abs=0.01)
    info = json.loads(path.read_text())["info"]
    assert info["keep_score"] == 0.5 and info["teacher"] == "stand-in" and info["fit"]["mode"] == "letterbox"
    # a floor above every score keeps nothing, and no empty frame unless asked
    pseudo_label(ScoredBoxes(), photos, REAL / "images", Fit("letterbox", (640, 480)),
                 SelfTrainOptions(keep_score=0.95), path, teacher="stand-in", progress=False)
    assert json.loads(path.read_text())["images"] == []
    counts = pseudo_label(ScoredBoxes(), photos, REAL / "images", Fit("letterbox", (640, 480)),
                          SelfTrainOptions(keep_score=0.95, keep_empty=True), path, teacher="stand-in", progress=False)
    assert counts["frames"] == 2 and counts["fruits"] == 0


def test_photos_of_one_split_only(tmp_path):
    split = tmp_path / "split.json"
    split.write_text(json.dumps({"group_pattern": r"^(DSC_\d+)_", "splits": {"train": ["DSC_1107"], "val": ["DSC_1115"]}}))
    photos = photos_to_label(REAL / "images", (load_split(split), "train"))
    assert [p.name for p in photos] == ["DSC_1107_17kv4r33k_12.jpg"]
    with pytest.raises(CocoError, match="no split 'test'"):
        photos_to_label(REAL / "images", (load_split(split), "test"))
    with pytest.raises(CocoError, match="not a folder"):
        photos_to_label(tmp_path / "nowhere")


def _tiny_checkpoint(folder: Path) -> Path:
    from harvest_bt.detection.checkpoints import save_detector
    from harvest_bt.detection.model import DetectorConfig, build_model

    config = DetectorConfig(backbone="mobilenet_v3_large_fpn", min_size=240, max_size=320)
    torch.manual_seed(0)
    return save_detector(build_model(config).eval(), config, folder)


def test_rounds_chain_their_teachers_and_a_second_call_resumes(tmp_path):
    start = _tiny_checkpoint(tmp_path / "start")
    calls = []

    def train(out, init_from, real, real_images, resume):
        calls.append({"out": out, "init_from": Path(init_from), "real": real, "resume": resume})
        if not (out / "best").exists():
            shutil.copytree(start, out / "best")
        (out / "state.pt").write_bytes(b"")
        return {"step": 1, "interrupted": False}

    photos = photos_to_label(REAL / "images")
    options = SelfTrainOptions(rounds=2, keep_score=0.01, keep_empty=True)
    rounds = self_train(start, photos, REAL / "images", tmp_path / "st", options, train, progress=False)
    assert [r["round"] for r in rounds] == [1, 2] and all(r["photos"] == 2 for r in rounds)
    assert calls[0]["init_from"] == start and calls[1]["init_from"] == tmp_path / "st" / "round-1" / "run" / "best"
    assert calls[1]["real"] == tmp_path / "st" / "round-2" / "pseudo.json" and not calls[0]["resume"]
    first = (tmp_path / "st" / "round-1" / "pseudo.json").read_text()
    self_train(start, photos, REAL / "images", tmp_path / "st", options, train, progress=False)
    assert all(c["resume"] for c in calls[2:]) and (tmp_path / "st" / "round-1" / "pseudo.json").read_text() == first
    assert json.loads((tmp_path / "st" / "self_train.json").read_text())["options"]["rounds"] == 2


@pytest.mark.parametrize("kwargs, needle", [({"rounds": 0}, "rounds"), ({"keep_score": 0.0}, "keep_score")])
def test_bad_options(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        SelfTrainOptions(**kwargs)


def test_an_unreadable_photo_is_skipped(tmp_path):
    folder = tmp_path / "photos"
    folder.mkdir()
    shutil.copy(REAL / "images" / "DSC_1107_17kv4r33k_12.jpg", folder)
    (folder / "broken.jpg").write_bytes(b"not a jpeg")
    counts = pseudo_label(ScoredBoxes(), photos_to_label(folder), folder, Fit("letterbox", (640, 480)),
                          SelfTrainOptions(keep_score=0.5), tmp_path / "p.json", teacher="stand-in", progress=False)
    assert counts["unreadable"] == 1 and counts["frames"] == 1
    assert np.isclose(json.loads((tmp_path / "p.json").read_text())["annotations"][0]["score"], 0.9)


def test_the_command_end_to_end_on_tiny_inputs(tmp_path, capsys):
    from harvest_bt.cli import main
    from tiny_detector import write_dataset

    renders = write_dataset(tmp_path / "renders", n_images=2)
    start = _tiny_checkpoint(tmp_path / "start")
    out = tmp_path / "st"
    split = tmp_path / "split.json"
    split.write_text(json.dumps({"group_pattern": r"^(DSC_\d+)_", "splits": {"train": ["DSC_1107"], "val": ["DSC_1115"]}}))
    argv = ["self-train", "--detector", str(start), "--photos", str(REAL / "images"), "--photos-split", f"{split}:train",
            "--val-split", f"{split}:val", "--coco", str(renders),
            "--out", str(out), "--rounds", "1", "--keep-score", "0.01", "--keep-empty", "--real-ratio", "0.5",
            "--steps", "1", "--batch-size", "2", "--save-every", "1", "--eval-every", "1",
            "--val", str(REAL / "coco.json"), "--val-images", str(REAL / "images"), "--device", "cpu"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "round 1:" in printed and "finished" in printed
    run = json.loads((out / "round-1" / "run" / "run.json").read_text())
    assert run["real"]["images"] == 1 and run["val"]["images"] == 1 and (out / "round-1" / "run" / "best" / "detector.json").exists()
    assert main(argv) == 0  # again: nothing to label, the finished round resumes and stops at once
    assert main([*argv[:-4], "--real-ratio", "0"]) == 2
    assert "--real-ratio" in capsys.readouterr().err
