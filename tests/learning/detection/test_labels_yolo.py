"""YOLO labels read by load_labels: Ultralytics detect, segment and pose rows in pixels of the image
(keypoints continuous → pixel index, hand-computed), the data.yaml layouts (folders, lists, ``../``,
a stale ``path``), CVAT's YOLO 1.1 and Label Studio's export, and one-line errors naming the label
file and the line."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from harvest_bt.learning.detection.coco import CocoError
from harvest_bt.learning.detection.labels import load_labels

H, W = 20, 40


def _image(path: Path, height: int = H, width: int = W) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.zeros((height, width, 3), np.uint8))
    return path


def _text(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def _ultralytics(root: Path, rows: str, yaml_extra: str = "", names: str = "[apple, leaf]") -> Path:
    _image(root / "images" / "train" / "a.png")
    _text(root / "labels" / "train" / "a.txt", rows)
    return _text(root / "data.yaml", f"path: /nowhere/else\ntrain: images/train\nnames: {names}\n{yaml_extra}")


def test_detect_and_segment_rows_in_pixels(tmp_path):
    _ultralytics(tmp_path, "0 0.5 0.5 0.5 0.5\n\n1 0.1 0.1 0.2 0.2\n0 0.25 0.25 0.75 0.25 0.75 0.75 0.25 0.75\n")
    data = load_labels(tmp_path)   # `path` names a folder that is not here: the data.yaml's folder is the root
    image = data.images[0]
    assert (image.path, image.width, image.height) == (tmp_path / "images" / "train" / "a.png", W, H)
    box, leaf, poly = image.annotations
    assert not box.has_mask and box.bbox == [10.0, 5.0, 20.0, 10.0] and box.keypoint is None
    assert leaf.bbox == pytest.approx([0.0, 0.0, 8.0, 4.0])
    assert poly.segmentation == [[10.0, 5.0, 30.0, 5.0, 30.0, 15.0, 10.0, 15.0]] and poly.bbox == [10.0, 5.0, 20.0, 10.0]
    assert poly.mask(H, W)[5:15, 10:30].all() and poly.mask(H, W).sum() == 200
    assert [a.id for a in image.annotations] == [1, 2, 3] and data.box_only == 2 and data.missing_keypoints == 1
    assert [a.extra["label"] for a in image.annotations] == ["apple", "leaf", "apple"]   # all classes count
    assert data.info["labels"]["classes"] == ["apple", "leaf"] and data.info["labels"]["split"] == "train"
    apples = load_labels(tmp_path / "data.yaml", classes=["apple"])
    assert len(apples.images[0].annotations) == 2 and apples.images[0].annotations[0].extra == {}
    with pytest.raises(CocoError, match=r"a\.txt: line 4: fruit without a harvest_point"):
        load_labels(tmp_path, allow_missing_keypoints=False)


@pytest.mark.parametrize("kpt, row, expected", [
    # u = kx·W − 0.5, v = ky·H − 0.5 (continuous → pixel index); visibility as written
    ("[1, 3]", "0 0.5 0.5 0.5 0.5 0.25 0.75 1", (9.5, 14.5, 1)),
    ("[1, 3]", "0 0.5 0.5 0.5 0.5 0.5 0.5 2", (19.5, 9.5, 2)),
    ("[1, 3]", "0 0.5 0.5 0.5 0.5 0.3 0.4 0", (0.0, 0.0, 0)),
    # two values: visible, unless at (0, 0), Ultralytics' "not labelled"
    ("[1, 2]", "0 0.5 0.5 0.5 0.5 0.0125 0.025", (0.0, 0.0, 2)),
    ("[1, 2]", "0 0.5 0.5 0.5 0.5 0 0", (0.0, 0.0, 0)),
])
def test_pose_rows_keypoint_convention(tmp_path, kpt, row, expected):
    _ultralytics(tmp_path, row + "\n", f"kpt_shape: {kpt}\nflip_idx: [0]\n")
    fruit = load_labels(tmp_path).images[0].annotations[0]
    assert fruit.keypoint == pytest.approx(expected) and fruit.keypoint[2] == expected[2]
    assert not fruit.has_mask and fruit.bbox == [10.0, 5.0, 20.0, 10.0]


def test_splits_lists_and_roboflow_relative_entries(tmp_path):
    for split in ("train", "valid"):
        _image(tmp_path / split / "images" / f"{split}.png")
        _text(tmp_path / split / "labels" / f"{split}.txt", "0 0.5 0.5 0.5 0.5\n")
    _text(tmp_path / "data.yaml", "train: ../train/images\nval: ../valid/images\nnames: {0: apple}\n")
    with pytest.raises(CocoError, match="has the splits train, val: choose one"):
        load_labels(tmp_path)
    val = load_labels(tmp_path, split="val")
    assert [im.path.name for im in val.images] == ["valid.png"] and val.n_annotations == 1
    with pytest.raises(CocoError, match="no split 'test'"):
        load_labels(tmp_path, split="test")
    # a .txt list (lines relative to the list, ./ too) and a list of entries
    _text(tmp_path / "lists" / "both.txt", "../train/images/train.png\n./../valid/images/valid.png\n")
    _text(tmp_path / "list.yaml", "path: .\ntrain: [lists/both.txt, valid/images]\nnames: [apple]\n")
    both = load_labels(tmp_path / "list.yaml")
    assert [im.path.name for im in both.images] == ["train.png", "valid.png", "valid.png"]
    assert [im.id for im in both.images] == [1, 2, 3] and [a.id for im in both.images for a in im.annotations] == [1, 2, 3]


def test_cvat_yolo_1_1_with_and_without_images(tmp_path):
    root = tmp_path / "cvat"
    _text(root / "obj.names", "apple\nleaf\n\n")
    _text(root / "obj.data", "classes = 2\nnames = data/obj.names\ntrain = data/train.txt\nbackup = backup/\n")
    _text(root / "train.txt", "data/obj_train_data/a.png\ndata/obj_train_data/sub/b.png\n")
    _text(root / "obj_train_data" / "a.txt", "1 0.5 0.5 0.5 0.5\n")
    _text(root / "obj_train_data" / "sub" / "b.txt", "0 0.25 0.25 0.5 0.5\n")
    _image(root / "obj_train_data" / "a.png")
    _image(root / "obj_train_data" / "sub" / "b.png", 10, 10)
    data = load_labels(root / "obj.data")
    assert [im.path for im in data.images] == [root / "obj_train_data" / "a.png", root / "obj_train_data" / "sub" / "b.png"]
    assert data.images[1].annotations[0].bbox == [0.0, 0.0, 5.0, 5.0] and data.path == root / "obj.names"
    # exported without images: the photos come from --images, by their path under obj_train_data/
    photos = tmp_path / "photos"
    _image(photos / "a.png"), _image(photos / "sub" / "b.png", 10, 10)
    for p in root.rglob("*.png"):
        p.unlink()
    again = load_labels(root, photos, classes=["leaf"])
    assert [im.path for im in again.images] == [photos / "a.png", photos / "sub" / "b.png"]
    assert again.n_annotations == 1
    with pytest.raises(CocoError, match="missing or not an image .*train.txt line 1"):
        load_labels(root)


def test_label_studio_yolo_export(tmp_path):
    _text(tmp_path / "classes.txt", "Apple\n")
    _text(tmp_path / "notes.json", '{"categories": [{"id": 0, "name": "Apple"}]}')
    _image(tmp_path / "images" / "x.png"), _image(tmp_path / "images" / "y.png")
    _text(tmp_path / "labels" / "x.txt", "0 0.5 0.5 0.5 0.5\n")
    data = load_labels(tmp_path)      # y has no label file: a frame without fruits
    assert [len(im.annotations) for im in data.images] == [1, 0] and data.path == tmp_path / "classes.txt"
    with pytest.raises(CocoError, match="one split"):
        load_labels(tmp_path, split="val")


@pytest.mark.parametrize("rows, extra, message", [
    ("0 0.5 0.5 0.5\n", "", "line 1: expected 5 values (class cx cy w h) or a polygon"),
    ("0 0.5 0.5 0.5 0.5\n0 0.5 x 0.5 0.5\n", "", "line 2: not numbers"),
    ("2 0.5 0.5 0.5 0.5\n", "", "line 1: class 2 is not one of the set's 2 classes"),
    ("0.5 0.5 0.5 0.5 0.5\n", "", "line 1: class 0.5 is not one"),
    ("0 0.5 0.5 1.5 0.5\n", "", "line 1: coordinate 1.5 is not normalised"),
    ("0 0.5 0.5 0 0.5\n", "", "line 1: a box of no size"),
    ("0 0.1 0.1 0.2 0.2 0.3 0.3\n", "", "line 1: the polygon has no area"),
    ("0 0.5 0.5 0.5 0.5\n", "kpt_shape: [1, 3]\n", "line 1: expected 8 values (class cx cy w h kx ky v"),
    ("0 0.5 0.5 0.5 0.5 0.1 0.1 3\n", "kpt_shape: [1, 3]\n", "line 1: keypoint visibility 3"),
    ("0 0.5 0.5 0.5 0.5 nan 0.1 2\n", "kpt_shape: [1, 3]\n", "line 1: not finite"),
])
def test_malformed_rows_name_the_file_and_line(tmp_path, rows, extra, message):
    _ultralytics(tmp_path, rows, extra)
    with pytest.raises(CocoError) as err:
        load_labels(tmp_path)
    text = str(err.value)
    assert text.startswith(str(tmp_path / "labels" / "train" / "a.txt") + ": ") and message in text and "\n" not in text


@pytest.mark.parametrize("yaml_text, message", [
    ("train: [unclosed\n", "not YAML"),
    ("- a list\n", "not a data.yaml"),
    ("train: images/train\n", "names: expected the class names"),
    ("train: images/train\nnames: {0: a, 2: b}\n", "the indices must be 0 to 1"),
    ("train: images/train\nnames: [a]\nkpt_shape: [17, 3]\n", "kpt_shape: expected [1, 2] or [1, 3]"),
    ("train: images/train\nnames: [a]\nkpt_shape: [1, 3]\nflip_idx: [1]\n", "flip_idx: expected [0]"),
    ("train: images/nope\nnames: [a]\n", "train: images/nope is not a folder of images"),
    ("names: [a]\n", "names no split"),
])
def test_malformed_data_yaml_is_one_line(tmp_path, yaml_text, message):
    _image(tmp_path / "images" / "train" / "a.png")
    path = _text(tmp_path / "data.yaml", yaml_text)
    with pytest.raises(CocoError) as err:
        load_labels(path)
    assert str(err.value).startswith(str(path)) and message in str(err.value) and "\n" not in str(err.value)


def test_unreadable_image_is_named_with_what_listed_it(tmp_path):
    _ultralytics(tmp_path, "0 0.5 0.5 0.5 0.5\n")
    (tmp_path / "images" / "train" / "a.png").write_bytes(b"not a png")
    with pytest.raises(CocoError) as err:
        load_labels(tmp_path)
    assert str(err.value).startswith(str(tmp_path / "images" / "train" / "a.png")) and "data.yaml" in str(err.value)
