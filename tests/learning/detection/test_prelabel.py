"""prelabel on photographs with a detector that returns known masks: coco.json reads back in
pycocotools and in this project's reader with the masks, boxes and harvest points it was given,
label_studio.json is Label Studio's predictions format named as its config, a repeated or stopped
run goes on without running the detector again, and what it cannot use is one line; then the
command end to end with a tiny untrained network and with the shipped one."""

from __future__ import annotations

import argparse
import json
import xml.etree.ElementTree as ET

import cv2
import numpy as np
import pytest
import torch
from pycocotools.coco import COCO

from harvest_bt.cli.common import UsageError
from harvest_bt.cli.labels import add_label_commands
from harvest_bt.detection.checkpoints import save_detector
from harvest_bt.detection.model import build_model
from harvest_bt.learning.detection.coco import load_coco, mask_bbox
from harvest_bt.learning.detection.prelabel import (LS_LOCAL_FILES, PrelabelError, find_images, image_url,
                                                    mask_polygons, polygons_mask, prelabel, weights_digest)
from harvest_bt.types import Detection
from tiny_detector import TINY, disc

SOURCE = {"checkpoint": "mock", "sha256": "a" * 64, "fit": {"mode": "none"}}
#: (centre, radius, confidence, harvest point) of what the mock finds in every photo: the third is
#: under c_min 0.5, the fourth is cut by the 80-px photos' right edge and its point lies past it
FRUITS = [((20.0, 22.0), 9.0, 0.9, (20.0, 26.5)), ((55.0, 35.0), 11.0, 0.7, (64.9, 44.9)),
          ((40.0, 8.0), 5.0, 0.2, (40.0, 10.0)), ((78.0, 50.0), 8.0, 0.6, (80.2, 50.0))]
KEPT = [f for f in FRUITS if f[2] >= 0.5]
NAMES = ["a.png", "c.bmp", "sub/b c.JPG"]


class MockDetector:
    """The detector: FRUITS's discs (clipped to the photo) on any photo; counts its calls, and call
    ``stop_at`` is a Ctrl-C."""

    def __init__(self, stop_at: int | None = None):
        self.calls, self.stop_at = 0, stop_at

    def __call__(self, rgb: np.ndarray) -> list[Detection]:
        self.calls += 1
        if self.calls == self.stop_at:
            raise KeyboardInterrupt
        shape = rgb.shape[:2]
        return [Detection(mask=disc(c, r, shape), u=np.array(u), confidence=conf) for c, r, conf, u in FRUITS]


@pytest.fixture
def photos(tmp_path):
    """NAMES (80×60, 80×60 and 100×70, one in a sub-folder with an upper-case suffix and a space),
    beside a hidden image and a text file, which are not photos to label."""
    root = tmp_path / "photos"
    (root / "sub").mkdir(parents=True)
    green = np.full((60, 80, 3), (40, 120, 40), np.uint8)
    cv2.imwrite(str(root / "a.png"), green)
    cv2.imwrite(str(root / "c.bmp"), green)
    cv2.imwrite(str(root / "sub" / "b c.JPG"), np.full((70, 100, 3), 90, np.uint8))
    cv2.imwrite(str(root / ".hidden.png"), green)
    (root / "notes.txt").write_text("not a photo")
    return root


def _run(photos, out, detector=None, source=SOURCE, **options):
    return prelabel(photos, out, detector or MockDetector(), source, progress=False, **options)


def _read(path):
    return json.loads(path.read_text())


def _source(out):
    """What the detections file says it holds the detections of (its first line)."""
    return json.loads((out / "detections.jsonl").read_text().splitlines()[0])["source"]


def test_photos_are_read_the_way_up_a_browser_shows_them(tmp_path):
    from PIL import Image

    (tmp_path / "photos").mkdir()
    exif = Image.Exif()
    exif[0x0112] = 6  # EXIF orientation: turned 90° clockwise on display
    Image.fromarray(np.zeros((40, 100, 3), np.uint8)).save(tmp_path / "photos" / "turned.jpg", exif=exif)
    _run(tmp_path / "photos", tmp_path / "labels")
    [image] = _read(tmp_path / "labels" / "coco.json")["images"]
    assert (image["width"], image["height"]) == (40, 100)


def test_images_are_found_in_sub_folders_and_not_in_the_output_folder(photos):
    (photos / "labels").mkdir()
    cv2.imwrite(str(photos / "labels" / "x.png"), np.zeros((8, 8, 3), np.uint8))
    found = find_images(photos, exclude=photos / "labels")
    assert [p.relative_to(photos).as_posix() for p in found] == NAMES


@pytest.mark.parametrize("masks", ["polygon", "rle"])
def test_coco_file_reads_back_with_the_detectors_masks_boxes_and_points(tmp_path, photos, masks):
    out = tmp_path / "labels"
    summary = _run(photos, out, masks=masks)
    assert (summary.images, summary.run, summary.resumed, summary.skipped) == (3, 3, 0, [])
    assert summary.annotations == 3 * len(KEPT) and not summary.interrupted
    coco = COCO(str(out / "coco.json"))
    assert [im["file_name"] for im in coco.dataset["images"]] == NAMES
    ours = load_coco(out / "coco.json", photos)
    assert all(im.path.is_file() for im in ours.images) and ours.missing_keypoints == ours.box_only == 0
    for im, read in zip(coco.dataset["images"], ours.images):
        width, height = im["width"], im["height"]
        assert (read.width, read.height) == (width, height) == cv2.imread(str(read.path)).shape[1::-1]
        anns = coco.loadAnns(coco.getAnnIds(imgIds=im["id"]))
        assert len(anns) == len(read.annotations) == len(KEPT)
        for ann, mine, (c, r, conf, u) in zip(anns, read.annotations, KEPT):
            truth = disc(c, r, (height, width))
            mask = coco.annToMask(ann).astype(bool)
            iou = (mask & truth).sum() / (mask | truth).sum()
            assert iou == 1.0 if masks == "rle" else iou > 0.95
            assert isinstance(ann["segmentation"], list if masks == "polygon" else dict)
            assert np.array_equal(mine.mask(height, width), mask)
            # box and area are the mask's as written (pixel edges), whatever reads them
            assert ann["bbox"] == mask_bbox(mask) and ann["area"] == mask.sum()
            # the harvest point in the pixel-index convention, as detected (clipped into the photo)
            point = (min(u[0], width - 1), min(u[1], height - 1))
            assert ann["keypoints"] == [*point, 2] and mine.keypoint == (*point, 2)
            assert ann["num_keypoints"] == 1 and ann["iscrowd"] == 0 and ann["score"] == conf
            assert mine.extra["score"] == conf
    if masks == "rle":  # the annotations are detections as pycocotools' evaluation takes them
        results = coco.loadRes(_read(out / "coco.json")["annotations"])
        assert sorted(a["score"] for a in results.dataset["annotations"]) == sorted(f[2] for f in KEPT * 3)


def test_polygons_trace_the_mask_on_pixel_edges():
    square = np.zeros((30, 40), bool)
    square[10:20, 5:25] = True
    [outline] = mask_polygons(square)
    corners = np.reshape(outline, (-1, 2))
    assert len(corners) == 4 and np.all(np.abs(corners - np.round(corners)) <= 0.125 + 1e-9)
    assert {tuple(v) for v in np.round(corners)} == {(5, 10), (5, 20), (25, 20), (25, 10)}
    assert np.array_equal(polygons_mask([outline], 30, 40), square)
    fruit = disc((40.3, 30.2), 20.0, (60, 80))
    traced = polygons_mask(mask_polygons(fruit), 60, 80)
    assert (traced & fruit).sum() / (traced | fruit).sum() > 0.99
    speck = fruit.copy()
    speck[2, 2] = True  # a part under a tenth of the fruit is dropped
    assert len(mask_polygons(speck)) == 1 and mask_polygons(np.zeros((5, 5), bool)) == []
    halves = disc((15, 15), 8, (30, 60)) | disc((45, 15), 8, (30, 60))
    assert len(mask_polygons(halves)) == 2 and np.array_equal(polygons_mask(mask_polygons(halves), 30, 60), halves)


def test_label_studio_tasks_are_predictions_named_as_the_config(tmp_path, photos):
    out = tmp_path / "labels"
    _run(photos, out)
    tasks, coco = _read(out / "label_studio.json"), _read(out / "coco.json")
    config = ET.fromstring((out / "label_studio_config.xml").read_text())
    [image] = config.findall("Image")
    assert image.get("value") == "$" + image.get("name")
    controls = {tag.get("name"): tag for tag in config if tag.tag.endswith("Labels")}
    assert sorted(t.tag for t in controls.values()) == ["KeyPointLabels", "PolygonLabels", "RectangleLabels"]
    assert all(t.get("toName") == image.get("name") for t in controls.values())
    assert isinstance(tasks, list) and len(tasks) == len(coco["images"]) == 3
    ids = []
    for task, im in zip(tasks, coco["images"]):
        width, height = im["width"], im["height"]
        assert task["data"] == {image.get("name"): LS_LOCAL_FILES + im["file_name"].replace(" ", "%20")}
        [prediction] = task["predictions"]
        anns = [a for a in coco["annotations"] if a["image_id"] == im["id"]]
        assert prediction["model_version"] == "mock@" + "a" * 12
        assert prediction["score"] == min(a["score"] for a in anns)
        for result in prediction["result"]:
            control = controls[result["from_name"]]
            assert result["type"] == control.tag.lower() and result["to_name"] == image.get("name")
            assert (result["original_width"], result["original_height"]) == (width, height)
            assert result["value"][result["type"]] == [control.find("Label").get("value")]
            ids.append(result["id"])
        of = lambda kind: [r["value"] for r in prediction["result"] if r["type"] == kind]
        boxes, polygons, points = of("rectanglelabels"), of("polygonlabels"), of("keypointlabels")
        assert len(boxes) == len(polygons) == len(points) == len(anns)  # a disc is one polygon
        scale = np.array([width, height]) / 100.0
        for box, polygon, point, ann in zip(boxes, polygons, points, anns):
            assert set(box) == {"x", "y", "width", "height", "rotation", "rectanglelabels"}
            x, y, w, h = ann["bbox"]
            assert np.allclose([box["x"] * scale[0], box["y"] * scale[1], box["width"] * scale[0],
                                box["height"] * scale[1]], [x, y, w, h], atol=1e-3)
            assert set(polygon) == {"points", "polygonlabels"}
            assert np.allclose(np.array(polygon["points"]) * scale, np.reshape(ann["segmentation"][0], (-1, 2)),
                               atol=1e-2)
            assert set(point) == {"x", "y", "width", "keypointlabels"}
            assert np.allclose([point["x"] * scale[0], point["y"] * scale[1]], ann["keypoints"][:2], atol=1e-3)
    assert len(ids) == len(set(ids))
    first = [r["value"] for r in tasks[0]["predictions"][0]["result"] if r["type"] == "keypointlabels"][0]
    assert (first["x"], first["y"]) == (25.0, round(26.5 / 60 * 100, 4))  # u / width × 100: the pixel index


def test_image_urls():
    assert image_url("sub/b c.JPG") == "/data/local-files/?d=sub/b%20c.JPG"
    assert image_url("sub/b c.JPG", "/data/local-files/?d=farm/") == "/data/local-files/?d=farm/sub/b%20c.JPG"
    assert image_url("a#1.png", "http://host/photos") == "http://host/photos/a%231.png"


def test_a_second_run_runs_only_what_changed(tmp_path, photos):
    out, detector = tmp_path / "labels", MockDetector()
    _run(photos, out, detector)
    first = (out / "coco.json").read_text()
    again = _run(photos, out, detector)
    assert detector.calls == 3 and (again.run, again.resumed) == (0, 3)
    assert (out / "coco.json").read_text() == first
    lower = _run(photos, out, detector, c_min=0.1, masks="rle")  # another floor or mask format: no inference
    assert detector.calls == 3 and lower.annotations == 3 * len(FRUITS)
    cv2.imwrite(str(photos / "c.bmp"), np.zeros((50, 90, 3), np.uint8))
    changed = _run(photos, out, detector)
    assert detector.calls == 4 and (changed.run, changed.resumed) == (1, 2)
    assert [(im["file_name"], im["width"]) for im in _read(out / "coco.json")["images"]][1] == ("c.bmp", 90)


def test_a_stopped_run_goes_on_where_it_stopped(tmp_path, photos):
    out = tmp_path / "labels"
    stopped = _run(photos, out, MockDetector(stop_at=2))
    assert stopped.interrupted and stopped.run == 1
    assert [im["file_name"] for im in _read(out / "coco.json")["images"]] == NAMES[:1]
    with open(out / "detections.jsonl", "a") as handle:
        handle.write('{"file": "c.bmp", "st')  # a run killed while writing a line
    detector = MockDetector()
    resumed = _run(photos, out, detector)
    assert detector.calls == 2 and (resumed.run, resumed.resumed) == (2, 1) and not resumed.interrupted
    assert [im["file_name"] for im in _read(out / "coco.json")["images"]] == NAMES
    assert len((out / "detections.jsonl").read_text().splitlines()) == 1 + 3


def test_another_detector_is_refused_unless_overwrite(tmp_path, photos):
    out = tmp_path / "labels"
    _run(photos, out)
    with pytest.raises(PrelabelError, match="holds the detections of mock .*--overwrite"):
        _run(photos, out, source={**SOURCE, "sha256": "b" * 64})
    with pytest.raises(PrelabelError, match="--overwrite"):
        _run(photos, out, source={**SOURCE, "fit": {"mode": "tiles"}})
    renamed = _run(photos, out, source={**SOURCE, "checkpoint": "mock-copy"})  # the same weights
    assert renamed.resumed == 3
    detector = MockDetector()
    other = _run(photos, out, detector, source={**SOURCE, "sha256": "b" * 64}, overwrite=True)
    assert detector.calls == 3 and other.run == 3
    assert _source(out)["sha256"] == "b" * 64


def test_an_unreadable_image_is_skipped_with_a_warning_and_tried_again(tmp_path, photos, capsys):
    (photos / "broken.jpg").write_bytes(b"not a jpeg")
    out = tmp_path / "labels"
    summary = _run(photos, out)
    assert summary.run == 3 and len(summary.skipped) == 1 and "broken.jpg" in summary.skipped[0]
    err = capsys.readouterr().err
    assert "warning: skipped" in err and "broken.jpg" in err
    assert "broken.jpg" not in [im["file_name"] for im in _read(out / "coco.json")["images"]]
    again = _run(photos, out)
    assert (again.run, again.resumed, len(again.skipped)) == (0, 3, 1)


def test_what_cannot_be_used_is_one_line(tmp_path, photos):
    (tmp_path / "empty").mkdir()
    cases = [((tmp_path / "none", tmp_path / "o"), {}, "no such folder"),
             ((tmp_path / "empty", tmp_path / "o"), {}, "no images"),
             ((photos, tmp_path / "o"), {"c_min": 1.5}, "--c-min"),
             ((photos, tmp_path / "o"), {"masks": "mesh"}, "--masks"),
             ((photos, photos / "a.png" / "o"), {}, "is a file, not a folder")]
    for (images, out), options, needle in cases:
        with pytest.raises(PrelabelError, match=needle) as caught:
            _run(images, out, **options)
        assert "\n" not in str(caught.value)
    (photos / "a.png").unlink()
    (photos / "c.bmp").unlink()
    (photos / "sub" / "b c.JPG").write_bytes(b"")
    with pytest.raises(PrelabelError, match="none of its 1 images could be read"):
        _run(photos, tmp_path / "o")


def _cli(argv: list[str]) -> int:
    """The prelabel command as harvest-bt runs it (its parser and handler)."""
    parser = argparse.ArgumentParser(prog="harvest-bt")
    add_label_commands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
    """Two tiny untrained detectors of other weights."""
    root = tmp_path_factory.mktemp("detectors")
    folders = []
    for seed in (0, 1):
        torch.manual_seed(seed)
        folders.append(save_detector(build_model(TINY), TINY, root / f"tiny{seed}"))
    return folders


def _photo(path, width, height):
    rgb = np.full((height, width, 3), (40, 120, 40), np.uint8)
    cv2.circle(rgb, (width // 2, height // 2), min(width, height) // 5, (230, 120, 20), -1)
    cv2.imwrite(str(path), rgb[..., ::-1])


def test_the_command_end_to_end(tmp_path, checkpoints, capsys):
    photos, out = tmp_path / "photos", tmp_path / "labels"
    photos.mkdir()
    _photo(photos / "p0.jpg", 200, 150)
    _photo(photos / "p1.png", 120, 160)
    argv = ["prelabel", str(photos), str(out), "--detector", str(checkpoints[0]), "--c-min", "0", "--fit", "tiles",
            "--url-prefix", "http://host/photos"]
    assert _cli(argv) == 0
    assert "2 images: 2 run now, 0 from an earlier run" in capsys.readouterr().out
    data = load_coco(out / "coco.json", photos)  # whatever an untrained network found, as valid fruits
    assert [(im.path.name, im.width, im.height) for im in data.images] == [("p0.jpg", 200, 150), ("p1.png", 120, 160)]
    digest = weights_digest(checkpoints[0] / "model.safetensors")
    assert _source(out) == {"checkpoint": str(checkpoints[0]), "sha256": digest,
                            "fit": {"mode": "tiles", "frame": [TINY.max_size, TINY.min_size], "overlap": 0.2,
                                    "merge_iou": 0.5}}
    assert [t["data"]["image"] for t in _read(out / "label_studio.json")] == ["http://host/photos/p0.jpg",
                                                                               "http://host/photos/p1.png"]
    assert _cli(argv) == 0
    assert "0 run now, 2 from an earlier run" in capsys.readouterr().out
    other = ["prelabel", str(photos), str(out), "--detector", str(checkpoints[1])]
    with pytest.raises(UsageError, match="--overwrite"):
        _cli(other)
    assert _cli(other + ["--overwrite", "--masks", "rle"]) == 0
    assert "2 run now" in capsys.readouterr().out
    with pytest.raises(UsageError, match="no shipped detector 'nope'"):
        _cli(["prelabel", str(photos), str(out), "--detector", "shipped:nope"])
    with pytest.raises(UsageError, match="--c-min"):
        _cli(["prelabel", str(photos), str(out), "--c-min", "2"])
    with pytest.raises(UsageError, match="no such folder"):
        _cli(["prelabel", str(tmp_path / "none"), str(out), "--detector", str(checkpoints[0])])


def test_the_shipped_detector_by_default(tmp_path, capsys):
    photos = tmp_path / "photos"
    photos.mkdir()
    _photo(photos / "p0.jpg", 320, 240)
    assert _cli(["prelabel", str(photos), str(tmp_path / "labels")]) == 0
    assert "1 image: 1 run now" in capsys.readouterr().out
    source = _source(tmp_path / "labels")
    assert source["checkpoint"] == "shipped:hp-detector" and source["fit"]["frame"] == [640, 480]
    load_coco(tmp_path / "labels" / "coco.json", photos)
