"""YOLO labels — Ultralytics' data.yaml sets (detect, segment, pose), CVAT's "YOLO 1.1" and Label
Studio's YOLO export — read as this project's :class:`..coco.CocoSet`.

Where the files are is :mod:`.yolo_layouts`' job; what a row means, and the conversion of YOLO's
normalised coordinates to this project's pixels (keypoints: ``u = kx·W − 0.5``), is
:mod:`.yolo_rows`'. Every image is opened for its size (YOLO's coordinates are fractions of it),
with OpenCV as training opens it.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from ..coco import CocoImage, CocoSet
from .classes import choose_classes
from .images import image_size
from .shared import labelled_set, provenance
from .yolo_layouts import find_layout
from .yolo_rows import read_rows


def read_yolo_labels(source: Path, images_dir: Path | None, split: str | None, classes: Iterable[str] | None,
                     allow_missing_keypoints: bool) -> CocoSet:
    """The split ``split`` of the YOLO set at ``source`` (module doc)."""
    layout = find_layout(source, images_dir, split)
    choice = choose_classes(layout.path, layout.names, classes)
    images: list[CocoImage] = []
    next_id = 1
    for image_id, frame in enumerate(layout.frames, 1):
        height, width = image_size(frame.image, frame.named_by)
        fruits = (read_rows(frame.labels, height, width, choice, layout.kpt_shape, allow_missing_keypoints, next_id)
                  if frame.labels.is_file() else [])
        next_id += len(fruits)
        images.append(CocoImage(image_id, frame.image, width, height, fruits, {}, frame.image.parent))
    classes_read = [layout.names[i] for i in sorted(choice.chosen)]
    return labelled_set(layout.path, images, provenance("yolo", source, layout.split, classes_read))
