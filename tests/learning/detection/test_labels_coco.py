"""COCO exports of labelling tools read by load_labels: box-only labels, CVAT's ``segmentation: []``
and attributes, Label Studio's image names, Roboflow's placeholder category and split folders, the
choice of classes, and one-line errors that name the file and the annotation."""

from __future__ import annotations

import json

import pytest

from harvest_bt.learning.detection.coco import CocoError, load_coco
from harvest_bt.learning.detection.labels import load_labels


def _write(path, annotations, categories, images=None):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({
        "images": images if images is not None else [{"id": 1, "file_name": "a.jpg", "width": 40, "height": 20}],
        "annotations": annotations, "categories": categories}))
    return path


def test_cvat_boxes_with_attributes_are_box_only_fruits(tmp_path):
    path = _write(tmp_path / "instances_default.json", [
        {"id": 1, "image_id": 1, "category_id": 1, "segmentation": [], "bbox": [2, 3, 10, 5], "area": 50,
         "iscrowd": 0, "attributes": {"occluded": True, "rotation": 0.0}},
        {"id": 2, "image_id": 1, "category_id": 1, "segmentation": [[1, 1, 9, 1, 9, 6, 1, 6]], "bbox": [1, 1, 8, 5],
         "iscrowd": 0, "attributes": {"occluded": False}}],
        [{"id": 1, "name": "apple", "supercategory": ""}])
    data = load_labels(path)
    box, poly = data.images[0].annotations
    assert not box.has_mask and box.bbox == [2, 3, 10, 5] and box.extra["attributes"]["occluded"] is True
    assert poly.has_mask and poly.keypoint is None and data.box_only == 1 and data.missing_keypoints == 1
    assert data.images[0].path == tmp_path / "a.jpg"
    assert data.info["labels"] == {"format": "coco", "source": str(path), "split": None, "classes": ["apple"]}
    with pytest.raises(CocoError, match="annotation 2 .*without a harvest_point"):
        load_labels(path, allow_missing_keypoints=False)


def test_roboflow_placeholder_category_is_no_class_and_classes_choose(tmp_path):
    categories = [{"id": 0, "name": "orchard-x1y2", "supercategory": "none"},
                  {"id": 1, "name": "apple", "supercategory": "orchard-x1y2"},
                  {"id": 2, "name": "leaf", "supercategory": "orchard-x1y2"}]
    anns = [{"id": 10, "image_id": 1, "category_id": 1, "segmentation": [], "bbox": [0, 0, 4, 4]},
            {"id": 11, "image_id": 1, "category_id": 2, "segmentation": [], "bbox": [5, 5, 4, 4]}]
    for split in ("train", "valid"):
        _write(tmp_path / split / "_annotations.coco.json", anns, categories)
    with pytest.raises(CocoError, match="splits train, valid: choose one"):
        load_labels(tmp_path)
    every = load_labels(tmp_path, split="valid")
    assert [a.extra["label"] for a in every.images[0].annotations] == ["apple", "leaf"]
    assert every.info["labels"]["classes"] == ["apple", "leaf"] and every.path == tmp_path / "valid" / "_annotations.coco.json"
    apples = load_labels(tmp_path, split="train", classes=["apple"])
    assert [a.id for a in apples.images[0].annotations] == [10] and "label" not in apples.images[0].annotations[0].extra
    with pytest.raises(CocoError) as err:
        load_labels(tmp_path, split="train", classes=["aple"])
    assert "'aple'" in str(err.value) and "apple" in str(err.value)
    with pytest.raises(CocoError, match="no split 'test'"):
        load_labels(tmp_path, split="test")


def test_label_studio_image_names_and_keypoints_per_category(tmp_path):
    (tmp_path / "images").mkdir()
    for name in ("a.jpg", "b.jpg", "c.jpg"):
        (tmp_path / "images" / name).write_bytes(b"")  # only their existence is looked at
    images = [{"id": 1, "file_name": "images/a.jpg", "width": 40, "height": 20},
              {"id": 2, "file_name": "/data/upload/1/b.jpg", "width": 40, "height": 20},
              {"id": 3, "file_name": "/data/local-files/?d=images/c.jpg", "width": 40, "height": 20}]
    categories = [{"id": 0, "name": "ripe", "keypoints": ["stem", "harvest_point"]},
                  {"id": 1, "name": "unripe", "keypoints": ["tip"]}]
    anns = [{"id": 1, "image_id": 1, "category_id": 0, "segmentation": [], "bbox": [1, 1, 5, 5],
             "keypoints": [1, 1, 2, 3.5, 4.0, 1]},
            {"id": 2, "image_id": 2, "category_id": 1, "segmentation": [], "bbox": [1, 1, 5, 5], "keypoints": [2, 3, 2]}]
    data = load_labels(_write(tmp_path / "result.json", anns, categories, images))
    assert [im.path for im in data.images] == [tmp_path / "images" / n for n in ("a.jpg", "b.jpg", "c.jpg")]
    assert data.images[0].annotations[0].keypoint == (3.5, 4.0, 1)   # harvest_point, as written
    assert data.images[1].annotations[0].keypoint == (2.0, 3.0, 2)   # the category's only keypoint
    # images elsewhere: the bare names under --images
    elsewhere = load_labels(tmp_path / "result.json", tmp_path / "images")
    assert elsewhere.images[0].path == tmp_path / "images" / "a.jpg"


def test_box_only_project_file_reads_as_load_coco_does(tmp_path):
    path = _write(tmp_path / "c.json", [{"id": 4, "image_id": 1, "category_id": 1, "bbox": [1, 2, 3, 4]}],
                  [{"id": 1, "name": "fruit", "keypoints": ["harvest_point"]}])
    ours, theirs = load_labels(path).images[0].annotations[0], load_coco(path).images[0].annotations[0]
    assert (ours.id, ours.bbox, ours.has_mask, ours.keypoint) == (theirs.id, theirs.bbox, theirs.has_mask, theirs.keypoint)


@pytest.mark.parametrize("annotations, categories, message", [
    ([{"id": 5, "image_id": 1, "category_id": 9, "bbox": [0, 0, 1, 1]}], [{"id": 1, "name": "apple"}],
     "annotation 5: category_id 9 is not in 'categories'"),
    ([{"id": 6, "image_id": 1, "category_id": 1, "segmentation": [], "bbox": [0, 0, 0, 3]}], [{"id": 1, "name": "apple"}],
     "annotation 6 (image 'a.jpg'): no mask and no usable box"),
    ([{"id": 7, "image_id": 3, "category_id": 1, "bbox": [0, 0, 2, 3]}], [{"id": 1, "name": "apple"}],
     "annotation 7 refers to image 3"),
    ([], [{"id": 1}], "'categories' must be a list of {id, name}"),
    ([], [{"id": 1, "name": "apple", "keypoints": ["a", "b"]}], "has keypoints ['a', 'b'] but no 'harvest_point'"),
])
def test_malformed_coco_is_one_line_naming_file_and_annotation(tmp_path, annotations, categories, message):
    path = _write(tmp_path / "bad.json", annotations, categories)
    with pytest.raises(CocoError) as err:
        load_labels(path)
    text = str(err.value)
    assert text.startswith(str(path)) and message in text and "\n" not in text


def test_a_single_file_has_no_split(tmp_path):
    path = _write(tmp_path / "c.json", [], [{"id": 1, "name": "apple"}])
    with pytest.raises(CocoError, match="one split already"):
        load_labels(path, split="train")
