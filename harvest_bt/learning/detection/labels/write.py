"""A read label set written as this project's COCO file (``convert-labels``), which
:func:`..coco.load_coco` and every detector command read without options.

The category block is the project's (:data:`..coco.CATEGORIES`: ``fruit``, keypoint
``harvest_point``). Image names (and render-frames' ``depth_file``) are written relative to the
output file's folder, so the file finds its images wherever the two are moved together. A fruit
keeps its mask as read (polygons or RLE) or ``segmentation: []`` for a box only (CVAT's way), its
box, ``area`` (of the mask, else of the box), its keypoint when it has one, and its extras
(``attributes``, ``label``, ``iscrowd``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ..coco import CocoAnnotation, CocoImage, CocoSet, write_coco


def write_labels(data: CocoSet, out: Path) -> None:
    """Write ``data`` to ``out`` (module doc), atomically (:func:`..coco.write_coco`)."""
    folder = out.parent.resolve()
    images, annotations = [], []
    for image in data.images:
        images.append(_image_record(image, folder))
        annotations.extend(_annotation_record(ann, image) for ann in image.annotations)
    write_coco(out, images, annotations, data.info)


def _relative(path: Path, folder: Path) -> str:
    return Path(os.path.relpath(path.resolve(), folder)).as_posix()


def _image_record(image: CocoImage, folder: Path) -> dict[str, Any]:
    extra = dict(image.extra)
    depth = image.depth_path()
    if depth is not None:
        extra["depth_file"] = _relative(depth, folder)
    return {"id": image.id, "file_name": _relative(image.path, folder), "width": image.width,
            "height": image.height, **extra}


def _annotation_record(ann: CocoAnnotation, image: CocoImage) -> dict[str, Any]:
    box = [round(v, 4) for v in ann.box(image.height, image.width)]
    if ann.has_mask:
        area = int(np.count_nonzero(ann.mask(image.height, image.width)))
    else:
        area = round(box[2] * box[3], 4)
    record: dict[str, Any] = {"id": ann.id, "image_id": image.id, "category_id": 1,
                              "segmentation": ann.segmentation if ann.has_mask else [], "bbox": box, "area": area,
                              "iscrowd": int(ann.is_crowd)}
    if ann.keypoint is not None:
        u, v, visibility = ann.keypoint
        record["keypoints"] = [round(u, 4), round(v, 4), visibility]
        record["num_keypoints"] = int(visibility > 0)
    record.update({k: v for k, v in ann.extra.items() if k != "iscrowd"})
    return record
