"""Splits by parent photo (splits.py): the committed apple split names no parent twice and covers
the set; drawing, selecting and refusing."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from harvest_bt.learning.detection.coco import CocoError, load_coco
from harvest_bt.learning.detection.splits import load_split, make_split, parse_split_option, select, write_split

ROOT = Path(__file__).resolve().parents[3]
APPLE_SPLIT = ROOT / "benchmarks" / "real_photos" / "apple_bbch81.split.json"
APPLE_SET = ROOT.parent / "shared" / "real-frames" / "apple_bbch81"
FIXTURE = ROOT / "tests" / "data" / "real_apple"


def test_the_committed_apple_split_names_no_parent_twice():
    content = json.loads(APPLE_SPLIT.read_text())
    parents = [g for groups in content["splits"].values() for g in groups]
    assert len(parents) == len(set(parents)) == 105 and set(content["splits"]) == {"train", "val", "test"}
    split = load_split(APPLE_SPLIT)  # refuses a group in two splits itself
    assert split.split_of("DSC_1115_17kv8r2k_11.jpg") in {"train", "val", "test"}


@pytest.mark.skipif(not (APPLE_SET / "coco.json").exists(), reason="the shared apple set is not beside this checkout")
def test_the_committed_apple_split_covers_the_set_as_it_says():
    data = load_coco(APPLE_SET / "coco.json", APPLE_SET / "images", allow_missing_keypoints=True)
    split = load_split(APPLE_SPLIT)
    content = json.loads(APPLE_SPLIT.read_text())
    seen = {}
    for name in ("train", "val", "test"):
        part = select(data, split, name)
        assert len(part.images) == content["frames"][name]
        assert sum(len(im.annotations) for im in part.images) == content["fruits"][name]
        for im in part.images:
            seen.setdefault(split.group_of(im.path.name), set()).add(name)
    assert all(len(names) == 1 for names in seen.values())
    assert sum(content["frames"].values()) == len(data.images) == 184


def test_the_fixture_frames_are_in_the_committed_split():
    data = load_coco(FIXTURE / "coco.json", FIXTURE / "images", allow_missing_keypoints=True)
    split = load_split(APPLE_SPLIT)
    assert sum(len(select(data, split, n).images) for n in ("train", "val", "test")) == 2


def _crops(tmp_path, parents: int = 12, per_parent: int = 3):
    images = [{"id": 1 + p * per_parent + c, "file_name": f"DSC_{1000 + p}_crop{c}.jpg", "width": 64, "height": 64}
              for p in range(parents) for c in range(per_parent)]
    anns = [{"id": im["id"], "image_id": im["id"], "category_id": 1, "bbox": [1, 1, 10, 10], "area": 100, "iscrowd": 0}
            for im in images]
    path = tmp_path / "coco.json"
    path.write_text(json.dumps({"images": images, "annotations": anns, "categories": [{"id": 1, "name": "fruit"}]}))
    return load_coco(path, allow_missing_keypoints=True)


def test_a_drawn_split_keeps_every_parents_crops_together(tmp_path):
    data = _crops(tmp_path)
    content = make_split(data, r"^(DSC_\d+)_", {"test": 0.25, "val": 0.25, "train": 0.5}, seed=3)
    assert content["frames"] == {"test": 9, "val": 9, "train": 18} and content["groups"] == {"test": 3, "val": 3, "train": 6}
    assert content == make_split(data, r"^(DSC_\d+)_", {"test": 0.25, "val": 0.25, "train": 0.5}, seed=3)
    write_split(tmp_path / "s.json", content)
    split = load_split(tmp_path / "s.json")
    for name in ("train", "val", "test"):
        for im in select(data, split, name).images:
            assert split.group_of(im.path.name) in content["splits"][name]


def test_bad_splits_and_frames_outside_them_are_refused(tmp_path):
    data = _crops(tmp_path, parents=2)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"group_pattern": r"^(DSC_\d+)_", "splits": {"a": ["DSC_1000"], "b": ["DSC_1000"]}}))
    with pytest.raises(CocoError, match="in splits 'a' and 'b'"):
        load_split(bad)
    bad.write_text(json.dumps({"group_pattern": r"^DSC_\d+_", "splits": {"a": []}}))
    with pytest.raises(CocoError, match="no group"):
        load_split(bad)
    partial = tmp_path / "partial.json"
    partial.write_text(json.dumps({"group_pattern": r"^(DSC_\d+)_", "splits": {"a": ["DSC_1000"]}}))
    with pytest.raises(CocoError, match="in no split"):
        select(data, load_split(partial), "a")
    with pytest.raises(CocoError, match="no split 'z'"):
        select(replace(data, images=data.images[:3]), load_split(partial), "z")
    with pytest.raises(CocoError, match="does not match"):
        make_split(data, r"^(IMG_\d+)_", {"a": 1.0})
    with pytest.raises(ValueError, match="FILE:NAME"):
        parse_split_option("val")
    assert parse_split_option("C:/x/s.json:val") == (Path("C:/x/s.json"), "val")


def test_split_labels_draws_the_file_the_option_reads(tmp_path, capsys):
    from harvest_bt.cli import main

    data = _crops(tmp_path)
    out = tmp_path / "split.json"
    assert main(["split-labels", str(data.path), "--pattern", r"^(DSC_\d+)_", "--shares", "val=0.5,train=0.5",
                 "--out", str(out)]) == 0
    assert "val: 6 groups, 18 frames" in capsys.readouterr().out
    assert len(select(data, load_split(out), "train").images) == 18
    assert main(["split-labels", str(data.path), "--pattern", r"^(DSC_\d+)_", "--shares", "val=0,train=1",
                 "--out", str(out)]) == 2
    assert "--shares" in capsys.readouterr().err
