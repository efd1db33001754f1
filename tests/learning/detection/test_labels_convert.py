"""Format detection from the path, and ``convert-labels``: each format written as this project's COCO
and read back by load_coco unchanged (boxes, masks, keypoints, flags); bad input is one line."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from harvest_bt.cli.common import UsageError
from harvest_bt.cli.convert import add_convert_command
from harvest_bt.learning.detection.coco import CocoError, load_coco
from harvest_bt.learning.detection.labels import detect_format, load_labels


def _files(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    return root


@pytest.mark.parametrize("files, source, expected", [
    ({"c.json": "{}"}, "c.json", "coco"),
    ({"result.json": "{}"}, ".", "coco"),
    ({"train/_annotations.coco.json": "{}"}, ".", "coco"),
    ({"data.yaml": "", "notes.json": "{}"}, ".", "yolo"),
    ({"set.yml": ""}, "set.yml", "yolo"),
    ({"obj.names": "a"}, ".", "yolo"),
    ({"obj.data": ""}, "obj.data", "yolo"),
    ({"classes.txt": "a", "notes.json": "{}"}, ".", "yolo"),
    ({"a.xml": ""}, ".", "voc"),
    ({"Annotations/a.xml": ""}, ".", "voc"),
    ({"a.xml": ""}, "a.xml", "voc"),
])
def test_detect_format(tmp_path, files, source, expected):
    _files(tmp_path, files)
    assert detect_format(tmp_path / source) == expected


def test_undetectable_and_bad_format_are_one_line(tmp_path):
    _files(tmp_path, {"readme.md": "hi"})
    with pytest.raises(CocoError, match="cannot tell the labels' format"):
        load_labels(tmp_path)
    with pytest.raises(CocoError, match="cannot tell the labels' format from this file"):
        load_labels(tmp_path / "readme.md")
    with pytest.raises(CocoError, match="format 'kitti'"):
        load_labels(tmp_path, format="kitti")
    with pytest.raises(CocoError, match="no such file or folder"):
        load_labels(tmp_path / "nope")


def _convert(argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    add_convert_command(parser.add_subparsers())
    args = parser.parse_args(["convert-labels", *argv])
    return args.func(args)


def _yolo_pose(root: Path) -> Path:
    (root / "images" / "val").mkdir(parents=True)
    cv2.imwrite(str(root / "images" / "val" / "a.png"), np.zeros((20, 40, 3), np.uint8))
    _files(root, {"labels/val/a.txt": "1 0.5 0.5 0.5 0.5 0.25 0.75 2\n0 0.1 0.1 0.1 0.1 0 0 0\n",
                  "data.yaml": "val: images/val\nnames: [leaf, apple]\nkpt_shape: [1, 3]\nflip_idx: [0]\n"})
    return root


def test_yolo_pose_round_trip_through_convert_labels(tmp_path, capsys):
    source = _yolo_pose(tmp_path / "yolo")
    out = tmp_path / "out" / "coco.json"
    assert _convert([str(source), str(out), "--classes", "apple"]) == 0
    said = capsys.readouterr().out
    assert f"wrote {out}: 1 images, 1 fruits (1 with a box only) from yolo" in said and "(val)" in said
    written = json.loads(out.read_text())
    assert written["images"][0]["file_name"] == "../yolo/images/val/a.png"
    assert written["categories"][0]["name"] == "fruit" and written["info"]["labels"]["classes"] == ["apple"]
    data = load_coco(out)   # this project's reader, no options
    fruit = data.images[0].annotations[0]
    assert data.images[0].path.resolve() == (source / "images" / "val" / "a.png").resolve()
    assert fruit.bbox == [10.0, 5.0, 20.0, 10.0] and not fruit.has_mask
    assert fruit.keypoint == (9.5, 14.5, 2)      # 0.25·40 − 0.5, 0.75·20 − 0.5: pixel index
    again = load_labels(out)
    assert again.images[0].annotations[0].keypoint == fruit.keypoint and again.box_only == 1


def test_masks_and_flags_round_trip(tmp_path):
    (tmp_path / "images").mkdir()
    cv2.imwrite(str(tmp_path / "images" / "a.png"), np.zeros((20, 40, 3), np.uint8))
    _files(tmp_path, {"classes.txt": "apple\n", "labels/a.txt": "0 0.25 0.25 0.75 0.25 0.75 0.75 0.25 0.75\n",
                      "voc/a.xml": "<annotation><filename>a.png</filename><size><width>40</width><height>20</height>"
                                   "</size><object><name>apple</name><difficult>1</difficult><bndbox><xmin>3</xmin>"
                                   "<ymin>4</ymin><xmax>12</xmax><ymax>9</ymax></bndbox></object></annotation>"})
    assert _convert([str(tmp_path), str(tmp_path / "seg.json")]) == 0
    seg = load_coco(tmp_path / "seg.json", allow_missing_keypoints=True).images[0].annotations[0]
    original = load_labels(tmp_path).images[0].annotations[0]
    assert np.array_equal(seg.mask(20, 40), original.mask(20, 40)) and seg.bbox == [10.0, 5.0, 20.0, 10.0]
    assert _convert([str(tmp_path / "voc"), str(tmp_path / "voc.json"), "--images", str(tmp_path / "images"),
                     "--format", "voc"]) == 0
    box = load_coco(tmp_path / "voc.json").images[0].annotations[0]
    assert box.bbox == [2.0, 3.0, 10.0, 6.0] and box.extra["attributes"] == {"difficult": True}
    assert json.loads((tmp_path / "voc.json").read_text())["annotations"][0]["area"] == 60.0


def test_convert_bad_input_is_a_usage_error(tmp_path):
    source = _yolo_pose(tmp_path / "yolo")
    (source / "labels" / "val" / "a.txt").write_text("1 0.5 0.5\n")
    with pytest.raises(UsageError) as err:
        _convert([str(source), str(tmp_path / "o.json")])
    assert "a.txt: line 1: expected 8 values" in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(UsageError, match="classes: no class 'pear'"):
        _convert([str(source), str(tmp_path / "o.json"), "--classes", "pear"])
    coco = _files(tmp_path, {"c.json": json.dumps({"images": [{"id": 1, "file_name": "a", "width": 4, "height": 4}],
                                                   "categories": [{"id": 1, "name": "apple"}]})}) / "c.json"
    with pytest.raises(UsageError, match="is the file being read"):
        _convert([str(coco), str(coco)])
    assert not (tmp_path / "o.json").exists()
