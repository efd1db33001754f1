"""Pascal VOC XML read by load_labels: 1-based inclusive corners → COCO's continuous boxes (by hand),
difficult/truncated/occluded and CVAT's attributes kept where the evaluation's counting rules read
them, VOC's ImageSets splits and JPEGImages, and one-line errors naming the file and the object."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from harvest_bt.learning.detection.coco import CocoError
from harvest_bt.learning.detection.labels import load_labels


def _object(name="apple", box=(11, 6, 30, 15), flags="", attributes=""):
    xmin, ymin, xmax, ymax = box
    return (f"<object><name>{name}</name>{flags}<bndbox><xmin>{xmin}</xmin><ymin>{ymin}</ymin>"
            f"<xmax>{xmax}</xmax><ymax>{ymax}</ymax></bndbox>{attributes}</object>")


def _xml(path: Path, objects: str, filename="a.jpg", size="<size><width>40</width><height>20</height><depth>3</depth></size>"):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"<annotation><folder>x</folder><filename>{filename}</filename>{size}{objects}</annotation>")
    return path


def test_boxes_flags_and_attributes(tmp_path):
    cvat = ("<attributes><attribute><name>ripe</name><value>true</value></attribute>"
            "<attribute><name>variety</name><value>gala</value></attribute></attributes>")
    _xml(tmp_path / "a.xml", _object(box=(11, 6, 30, 15), flags="<truncated>1</truncated><difficult>0</difficult>")
         + _object(box=(1, 1, 1, 1), flags="<difficult>1</difficult><occluded>1</occluded>", attributes=cvat)
         + _object(name="leaf", box=(2, 2, 5, 5)))
    data = load_labels(tmp_path, classes=["apple"])
    image = data.images[0]
    assert image.path == tmp_path / "a.jpg" and (image.width, image.height) == (40, 20)
    big, one = image.annotations
    # pixels 11…30 (1-based, inclusive) are 0-based 10…29: [10, 20) wide 20
    assert big.bbox == [10.0, 5.0, 20.0, 10.0] and one.bbox == [0.0, 0.0, 1.0, 1.0]
    assert not big.has_mask and big.keypoint is None and data.box_only == 2 and [big.id, one.id] == [1, 2]
    assert big.extra["attributes"] == {"truncated": True, "difficult": False}
    assert one.extra["attributes"] == {"difficult": True, "occluded": True, "ripe": True, "variety": "gala"}
    assert data.info["labels"]["classes"] == ["apple"]
    every = load_labels(tmp_path / "a.xml")
    assert [a.extra["label"] for a in every.images[0].annotations] == ["apple", "apple", "leaf"]


def test_voc_root_splits_and_size_from_the_image(tmp_path):
    _xml(tmp_path / "Annotations" / "001.xml", _object(), filename="001.png", size="<size><width>0</width><height>0</height></size>")
    _xml(tmp_path / "Annotations" / "002.xml", _object(), filename="002.png")
    (tmp_path / "ImageSets" / "Main").mkdir(parents=True)
    (tmp_path / "ImageSets" / "Main" / "val.txt").write_text("001\n\n")
    (tmp_path / "JPEGImages").mkdir()
    cv2.imwrite(str(tmp_path / "JPEGImages" / "001.png"), np.zeros((24, 48, 3), np.uint8))
    val = load_labels(tmp_path, split="val")
    image = val.images[0]
    assert len(val.images) == 1 and image.path == tmp_path / "JPEGImages" / "001.png"
    assert (image.width, image.height) == (48, 24)   # LabelImg's 0 × 0: read from the image
    assert [im.path.name for im in load_labels(tmp_path).images] == ["001.png", "002.png"]
    with pytest.raises(CocoError, match="no split 'test'"):
        load_labels(tmp_path, split="test")
    (tmp_path / "ImageSets" / "Main" / "val.txt").write_text("001\n003\n")
    with pytest.raises(CocoError, match=r"val\.txt: line 2: no 003\.xml"):
        load_labels(tmp_path, split="val")


@pytest.mark.parametrize("objects, message", [
    (_object(name=""), "object 0: no <name>"),
    (_object() + _object(box=("a", 1, 2, 3)), "object 1 ('apple'): <bndbox> needs xmin, ymin, xmax and ymax as numbers"),
    ("<object><name>apple</name></object>", "object 0 ('apple'): <bndbox> needs"),
    (_object(box=(10, 1, 5, 3)), "object 0 ('apple'): <bndbox> needs xmin ≤ xmax"),
    (_object(flags="<difficult>yes</difficult>"), "object 0 ('apple'): <difficult> must be 0 or 1"),
])
def test_malformed_objects_name_the_file_and_object(tmp_path, objects, message):
    path = _xml(tmp_path / "bad.xml", objects)
    with pytest.raises(CocoError) as err:
        load_labels(tmp_path)
    assert str(err.value).startswith(f"{path}: ") and message in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("text, message", [
    ("<annotation><filename>a.jpg</filename>", "not XML"),
    ("<labels/>", "its root is <labels>"),
    ("<annotation><size><width>4</width></size></annotation>", "no <filename>"),
    ("<annotation><filename>a.jpg</filename><size><width>w</width><height>4</height></size></annotation>",
     "<size>: height and width must be numbers"),
])
def test_malformed_files(tmp_path, text, message):
    path = tmp_path / "bad.xml"
    path.write_text(text)
    with pytest.raises(CocoError) as err:
        load_labels(path)
    assert str(err.value).startswith(f"{path}: ") and message in str(err.value) and "\n" not in str(err.value)
