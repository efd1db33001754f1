"""The COCO reader and writer: render-frames' files, and files from annotation tools (polygons,
uncompressed RLE, with or without the keypoint), with one-line errors for what cannot be used."""

from __future__ import annotations

import json

import numpy as np
import pytest

from harvest_bt.learning.detection.coco import (CocoError, coco_annotation, encode_mask, load_coco, mask_bbox,
                                                write_coco)
from tiny_detector import H, W, disc, write_dataset


def _file(tmp_path, annotations, categories=None, images=None):
    data = {"images": images if images is not None else [{"id": 1, "file_name": "a.png", "width": 10, "height": 8}],
            "annotations": annotations,
            "categories": categories if categories is not None else
            [{"id": 3, "name": "fruit", "keypoints": ["harvest_point"], "skeleton": []}]}
    path = tmp_path / "c.json"
    path.write_text(json.dumps(data))
    return path


def test_round_trip_keeps_masks_keypoints_and_extras(tmp_path):
    path = write_dataset(tmp_path, n_images=3)
    data = load_coco(path)
    assert len(data.images) == 3 and data.n_annotations == 6 and data.missing_keypoints == 0
    first = data.images[0]
    assert first.path == tmp_path / "images" / "f000.png" and first.layout_seed == 100
    mask = first.annotations[0].mask(H, W)
    assert mask.dtype == bool and mask.shape == (H, W) and 200 < mask.sum() < 300  # a disc of radius 9
    assert first.annotations[0].keypoint[2] == 2 and first.annotations[1].keypoint[2] == 1
    assert data.images[2].annotations[1].keypoint == (0.0, 0.0, 0)  # outside the image
    assert first.annotations[1].extra["occlusion"] == pytest.approx(0.7)
    assert data.layout_seeds() == {100, 101, 102}


def test_annotation_record_by_hand():
    m = np.zeros((6, 8), bool)
    m[1:4, 2:7] = True
    rec = coco_annotation(5, 2, m, (3.0, 2.0, 2), occlusion=0.25)
    assert rec["bbox"] == [2.0, 1.0, 5.0, 3.0] and rec["area"] == 15
    assert rec["keypoints"] == [3.0, 2.0, 2] and rec["num_keypoints"] == 1 and rec["occlusion"] == 0.25
    hidden = coco_annotation(6, 2, m, (30.0, 20.0, 0))
    assert hidden["keypoints"] == [0.0, 0.0, 0] and hidden["num_keypoints"] == 0
    assert mask_bbox(np.zeros((3, 3), bool)) == [0.0, 0.0, 0.0, 0.0]


def test_polygons_and_uncompressed_rle_as_annotation_tools_write_them(tmp_path):
    square = [[2.0, 2.0, 6.0, 2.0, 6.0, 5.0, 2.0, 5.0]]   # CVAT / Label Studio polygon
    rle = {"size": [8, 10], "counts": [11, 3, 5, 3, 58]}    # uncompressed RLE (column-major runs)
    path = _file(tmp_path, [
        {"id": 1, "image_id": 1, "category_id": 3, "segmentation": square, "bbox": [2, 2, 4, 3],
         "keypoints": [4, 4, 2], "num_keypoints": 1, "area": 12, "iscrowd": 0},
        {"id": 2, "image_id": 1, "category_id": 3, "segmentation": rle, "keypoints": [1, 4, 1]}])
    data = load_coco(path)
    poly, run = data.images[0].annotations
    m = poly.mask(8, 10)
    assert m[3, 4] and not m[0, 0] and 10 <= m.sum() <= 20
    r = run.mask(8, 10)
    assert r.sum() == 6 and r[3:6, 1].all() and r[3:6, 2].all()


def test_a_fruit_without_harvest_point_is_one_line_unless_allowed(tmp_path):
    anns = [{"id": 7, "image_id": 1, "category_id": 3, "segmentation": encode_mask(disc((5, 4), 2, (8, 10))),
             "bbox": [3, 2, 5, 5]}]
    path = _file(tmp_path, anns)
    with pytest.raises(CocoError) as err:
        load_coco(path)
    text = str(err.value)
    assert "\n" not in text and str(path) in text and "annotation 7" in text and "a.png" in text
    assert "--allow-missing-keypoints" in text
    data = load_coco(path, allow_missing_keypoints=True)
    assert data.missing_keypoints == 1 and data.images[0].annotations[0].keypoint is None
    # a category without keypoints at all is the same case
    path = _file(tmp_path, anns, categories=[{"id": 3, "name": "fruit"}])
    with pytest.raises(CocoError, match="without a harvest_point"):
        load_coco(path)


@pytest.mark.parametrize("content, message", [
    ("{not json", "not a JSON file"),
    (json.dumps({"annotations": []}), "no 'images' list"),
    (json.dumps({"images": [], "categories": [{"id": 1, "name": "fruit"}]}), "has no images"),
    (json.dumps({"images": [{"id": 1}], "categories": [{"id": 1, "name": "fruit"}]}), "needs id, file_name"),
    (json.dumps({"images": [{"id": 1, "file_name": "a", "width": 4, "height": 4}],
                 "categories": [{"id": 1, "name": "leaf"}, {"id": 2, "name": "stem"}]}), "no 'fruit' category"),
    (json.dumps({"images": [{"id": 1, "file_name": "a", "width": 4, "height": 4}],
                 "annotations": [{"id": 1, "image_id": 9, "category_id": 1, "segmentation": [[0, 0, 1, 0, 1, 1]]}],
                 "categories": [{"id": 1, "name": "fruit", "keypoints": ["harvest_point"]}]}), "image 9"),
    (json.dumps({"images": [{"id": 1, "file_name": "a", "width": 4, "height": 4}],
                 "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "segmentation": "x", "keypoints": [1, 1, 2]}],
                 "categories": [{"id": 1, "name": "fruit", "keypoints": ["harvest_point"]}]}), "RLE or polygons"),
])
def test_broken_files_are_one_line_naming_the_file(tmp_path, content, message):
    path = tmp_path / "broken.json"
    path.write_text(content)
    with pytest.raises(CocoError) as err:
        load_coco(path)
    assert message in str(err.value) and str(path) in str(err.value) and "\n" not in str(err.value)


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(CocoError, match="no such file"):
        load_coco(tmp_path / "nope.json")
    with pytest.raises(CocoError, match="is a directory"):
        load_coco(tmp_path)


def test_write_is_atomic_and_readable(tmp_path):
    path = tmp_path / "w.json"
    m = disc((5, 4), 2, (8, 10))
    write_coco(path, [{"id": 1, "file_name": "a.png", "width": 10, "height": 8}],
               [{**coco_annotation(1, 1, m, (5.0, 5.0, 2))}], {"description": "t"})
    assert not (tmp_path / "w.json.tmp").exists()
    data = load_coco(path)
    assert np.array_equal(data.images[0].annotations[0].mask(8, 10), m)


def test_image_and_depth_files_resolve_against_the_images_folder(tmp_path):
    images = [{"id": 1, "file_name": "cam/left/a.png", "width": 10, "height": 8, "depth_file": "depth/a.png"}]
    path = _file(tmp_path, [], images=images)
    image = load_coco(path, images_dir=tmp_path / "frames").images[0]
    assert image.path == tmp_path / "frames" / "cam" / "left" / "a.png"
    assert image.depth_path() == tmp_path / "frames" / "depth" / "a.png"
