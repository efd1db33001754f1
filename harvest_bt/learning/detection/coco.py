"""The detector's datasets in COCO format: written by ``render-frames``, read for training and
evaluation, the same reader for a user's own annotated frames (docs/design.md §12).

A dataset is one category (``fruit``) with a one-keypoint skeleton (``harvest_point``). Per
annotation: the instance mask as RLE (a polygon, as CVAT and Label Studio export, is read too), its
tight box ``[x, y, w, h]``, ``area``, and ``keypoints = [u, v, visibility]`` with COCO's visibility —
2 visible, 1 labelled but hidden (behind a leaf, or on the far side of the fruit), 0 not labelled
(outside the image; then u = v = 0). Keypoints are in COCO's pixel-index convention: pixel (i, j)
has its centre at u = i, v = j, as OpenCV and the method's projections (eq. 5–6) have it.

**Box-only labels** (what most users have: a detector's export, a labelling tool's boxes, the real
photographs a grower labels): an annotation with no mask (``segmentation`` missing, null or ``[]``)
and a box ``[x, y, w, h]`` of positive size is kept as a box (``has_mask`` False): it trains the box
and class heads (and the keypoint head when it has a harvest point, as Ultralytics pose labels do),
not the mask head, and is evaluated by box AP (docs/design.md §12). A missing keypoint is not an
error there: no fruit without a mask is asked for one.

What ``render-frames`` adds (a reader needs none of it): per image ``depth_file`` (16-bit PNG, depth
× ``depth_scale`` = metres, 0 = no depth), ``intrinsics`` {fx, fy, cx, cy}, ``camera_pose`` (T_BC, 4×4),
``layout_seed``, ``source`` (where the view came from); per annotation ``occlusion`` (φ of eq. 7 from
the ground truth), ``harvest_point_camera`` (the annotated point in the camera frame, m) and
``fruit_id``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from harvest_bt.detection.model import CATEGORY, KEYPOINT
from harvest_bt.outputs import write_atomic

#: the category block of every dataset this project writes
CATEGORIES = [{"id": 1, "name": CATEGORY, "supercategory": CATEGORY, "keypoints": [KEYPOINT], "skeleton": []}]
#: metres per unit of the depth PNGs render-frames writes (millimetres)
DEPTH_SCALE = 0.001


class CocoError(ValueError):
    """A dataset file that cannot be used: the message is one line and names the file (and the
    image or annotation)."""


def encode_mask(mask: np.ndarray) -> dict[str, Any]:
    """Bool H×W → COCO compressed RLE (``counts`` as a str, JSON-ready)."""
    from pycocotools import mask as mask_utils

    rle = mask_utils.encode(np.asfortranarray(np.asarray(mask, dtype=np.uint8)))
    return {"size": [int(rle["size"][0]), int(rle["size"][1])], "counts": rle["counts"].decode("ascii")}


def mask_bbox(mask: np.ndarray) -> list[float]:
    """The tight box [x, y, w, h] of a bool mask, in COCO's convention (pixel edges)."""
    rows, cols = np.any(mask, axis=1), np.any(mask, axis=0)
    if not rows.any():
        return [0.0, 0.0, 0.0, 0.0]
    r0, r1 = np.flatnonzero(rows)[[0, -1]]
    c0, c1 = np.flatnonzero(cols)[[0, -1]]
    return [float(c0), float(r0), float(c1 - c0 + 1), float(r1 - r0 + 1)]


@dataclass
class CocoAnnotation:
    """One fruit: its mask (as stored: RLE or polygons; None for a box-only label), box, keypoint
    (u, v, visibility) or None when the file gives none, and the file's other fields (render-frames'
    extras, a labelling tool's ``attributes``)."""

    id: int
    segmentation: Any
    bbox: list[float] | None
    keypoint: tuple[float, float, int] | None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def has_mask(self) -> bool:
        """Whether the fruit is labelled with a mask (False: a box only)."""
        return self.segmentation is not None

    @property
    def is_crowd(self) -> bool:
        return bool(self.extra.get("iscrowd"))

    def box(self, height: int, width: int) -> list[float]:
        """The box [x, y, w, h] (pixel edges): the file's, else the mask's tight box."""
        if self.bbox is not None:
            return [float(b) for b in self.bbox]
        return mask_bbox(self.mask(height, width))

    def mask(self, height: int, width: int) -> np.ndarray:
        """The bool H×W mask (polygons and uncompressed RLE are converted); a ValueError for a
        box-only label (check :attr:`has_mask`)."""
        from pycocotools import mask as mask_utils

        seg = self.segmentation
        if seg is None:
            raise ValueError(f"annotation {self.id} is a box only: it has no mask")
        if isinstance(seg, list):                       # polygons
            rle = mask_utils.merge(mask_utils.frPyObjects(seg, height, width))
        elif isinstance(seg.get("counts"), list):       # uncompressed RLE
            rle = mask_utils.frPyObjects(seg, height, width)
        else:
            rle = {"size": seg["size"], "counts": seg["counts"].encode("ascii") if isinstance(seg["counts"], str)
                   else seg["counts"]}
        return mask_utils.decode(rle).astype(bool)


@dataclass
class CocoImage:
    """One frame: its file (resolved against ``root``, the images directory), size, annotations
    and the extra fields render-frames writes."""

    id: int
    path: Path
    width: int
    height: int
    annotations: list[CocoAnnotation]
    extra: dict[str, Any] = field(default_factory=dict)
    root: Path | None = None

    @property
    def layout_seed(self) -> int | None:
        return self.extra.get("layout_seed")

    def depth_path(self) -> Path | None:
        """The frame's depth PNG (resolved like the image), or None when the file names none."""
        name = self.extra.get("depth_file")
        return (self.root or self.path.parent) / name if name else None


@dataclass
class CocoSet:
    """A read dataset: its file, the images (in file order), how many fruits with a mask had no
    keypoint and how many are labelled with a box only."""

    path: Path
    images: list[CocoImage]
    info: dict[str, Any]
    missing_keypoints: int = 0
    box_only: int = 0

    def layout_seeds(self) -> set[int]:
        return {im.layout_seed for im in self.images if im.layout_seed is not None}

    @property
    def n_annotations(self) -> int:
        return sum(len(im.annotations) for im in self.images)


def _fail(path: Path, what: str) -> CocoError:
    return CocoError(f"{path}: {what}")


def load_coco(path: str | Path, images_dir: str | Path | None = None, allow_missing_keypoints: bool = False) -> CocoSet:
    """Read a COCO instances/keypoints file; ``images_dir`` (default: the file's folder) holds the
    ``file_name``s. The one category named ``fruit`` (or the file's only category) is read; its
    ``harvest_point`` keypoint (or its only keypoint) is the harvest point.

    A fruit with a mask but without the keypoint (no ``keypoints``, or a category without a
    keypoint) is a :class:`CocoError` naming it, unless ``allow_missing_keypoints``: then it is kept
    for the mask and box losses only (its keypoint is None). A fruit with no mask and a box is a
    box-only label (module doc). Every other defect — not JSON, no images, an annotation of an
    unknown image, a mask that is neither RLE nor polygons, a box-only label without a usable box, a
    missing image file — is a one-line CocoError too.
    """
    path = Path(path)
    return coco_from_dict(path, read_coco_json(path), images_dir, allow_missing_keypoints)


def read_coco_json(path: Path) -> dict[str, Any]:
    """The parsed content of a COCO file: a mapping with an ``images`` list, else a one-line CocoError."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise _fail(path, "no such file") from None
    except IsADirectoryError:
        raise _fail(path, "is a directory, not a COCO file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise _fail(path, f"not a JSON file ({e})") from None
    if not isinstance(data, dict) or not isinstance(data.get("images"), list):
        raise _fail(path, "not a COCO file (no 'images' list)")
    return data


def coco_from_dict(path: Path, data: dict[str, Any], images_dir: str | Path | None = None,
                   allow_missing_keypoints: bool = False) -> CocoSet:
    """:func:`load_coco` on content already read (:func:`read_coco_json`) — and perhaps adjusted, as
    the label readers adjust an annotation tool's export (``learning/detection/labels``); ``path``
    is the file the messages name and ``images_dir`` defaults to its folder."""
    base = Path(images_dir) if images_dir is not None else path.parent
    category, kp_index = _category(path, data)
    images: dict[int, CocoImage] = {}
    for i, im in enumerate(data["images"]):
        try:
            image_id, name = int(im["id"]), str(im["file_name"])
            width, height = int(im["width"]), int(im["height"])
        except (KeyError, TypeError, ValueError):
            raise _fail(path, f"images[{i}] needs id, file_name, width and height") from None
        if image_id in images:
            raise _fail(path, f"image id {image_id} appears twice")
        extra = {k: v for k, v in im.items() if k not in ("id", "file_name", "width", "height")}
        images[image_id] = CocoImage(image_id, base / name, width, height, [], extra, base)
    missing = box_only = 0
    for i, ann in enumerate(data.get("annotations") or []):
        if not isinstance(ann, dict):
            raise _fail(path, f"annotations[{i}] is not a mapping")
        if ann.get("category_id") != category:
            continue
        where = f"annotation {ann.get('id', i)}"
        image = images.get(ann.get("image_id"))
        if image is None:
            raise _fail(path, f"{where} refers to image {ann.get('image_id')!r}, which is not in 'images'")
        where += f" (image {image.path.name!r})"
        seg = ann.get("segmentation")
        bbox = ann.get("bbox")
        if not (isinstance(bbox, list) and len(bbox) == 4
                and all(isinstance(b, (int, float)) and not isinstance(b, bool) and math.isfinite(b) for b in bbox)):
            bbox = None  # recomputed from the mask by whoever needs it
        keypoint = _keypoint(ann, kp_index)
        if seg is None or seg == []:            # a box-only label
            if bbox is None or bbox[2] <= 0 or bbox[3] <= 0:
                raise _fail(path, f"{where}: no mask and no usable box (bbox [x, y, w, h] with w, h > 0), got "
                                  f"bbox {str(ann.get('bbox'))[:60]}")
            seg = None
            box_only += 1
        elif not (isinstance(seg, list) and all(isinstance(p, list) and len(p) >= 6 for p in seg)
                  or isinstance(seg, dict) and "counts" in seg and "size" in seg):
            raise _fail(path, f"{where}: the mask must be RLE or polygons, got {str(seg)[:60]!r}")
        elif isinstance(seg, dict) and [int(s) for s in seg["size"]] != [image.height, image.width]:
            raise _fail(path, f"{where}: mask size {seg['size']} is not the image's {[image.height, image.width]}")
        elif keypoint is None:
            if not allow_missing_keypoints:
                raise _fail(path, f"{where}: fruit without a {KEYPOINT} keypoint (label it, or allow fruits without "
                                  "one to train the mask and box only: --allow-missing-keypoints)")
            missing += 1
        extra = {k: v for k, v in ann.items()
                 if k not in ("id", "image_id", "category_id", "segmentation", "bbox", "keypoints", "num_keypoints",
                              "area", "iscrowd")}
        if ann.get("iscrowd"):
            extra["iscrowd"] = 1
        image.annotations.append(CocoAnnotation(int(ann.get("id", i)), seg, bbox, keypoint, extra))
    if not images:
        raise _fail(path, "has no images")
    return CocoSet(path, list(images.values()), dict(data.get("info") or {}), missing, box_only)


def _category(path: Path, data: dict[str, Any]) -> tuple[int, int | None]:
    """(category id of the fruit, index of its harvest-point keypoint or None)."""
    categories = data.get("categories") or []
    named = [c for c in categories if isinstance(c, dict) and c.get("name") == CATEGORY]
    if not named and len(categories) == 1 and isinstance(categories[0], dict):
        named = categories
    if not named:
        names = [c.get("name") for c in categories if isinstance(c, dict)]
        raise _fail(path, f"no {CATEGORY!r} category (categories: {names})")
    cat = named[0]
    keypoints = cat.get("keypoints") or []
    if KEYPOINT in keypoints:
        index = keypoints.index(KEYPOINT)
    elif len(keypoints) == 1:
        index = 0
    elif keypoints:
        raise _fail(path, f"category {cat.get('name')!r} has keypoints {keypoints} but no {KEYPOINT!r}")
    else:
        index = None
    return int(cat["id"]), index


def _keypoint(ann: dict[str, Any], index: int | None) -> tuple[float, float, int] | None:
    """(u, v, visibility) of the harvest point, or None when the annotation does not label it."""
    kps = ann.get("keypoints")
    if index is None or not isinstance(kps, list) or len(kps) < 3 * (index + 1):
        return None
    u, v, vis = kps[3 * index: 3 * index + 3]
    if not all(isinstance(x, (int, float)) for x in (u, v, vis)) or not (math.isfinite(u) and math.isfinite(v)):
        return None
    if int(vis) == 0:
        return (0.0, 0.0, 0)
    return (float(u), float(v), int(vis))


def write_coco(path: str | Path, images: list[dict[str, Any]], annotations: list[dict[str, Any]],
               info: dict[str, Any]) -> None:
    """Write a dataset atomically (a temporary file renamed over ``path``)."""
    write_atomic(Path(path), json.dumps({"info": info, "images": images, "annotations": annotations,
                                         "categories": CATEGORIES}))


def coco_annotation(ann_id: int, image_id: int, mask: np.ndarray, keypoint: tuple[float, float, int],
                    **extra: Any) -> dict[str, Any]:
    """The COCO record of one fruit: RLE mask, tight box, area, keypoint (visibility 0: u = v = 0)."""
    u, v, vis = keypoint
    if vis == 0:
        u = v = 0.0
    return {"id": int(ann_id), "image_id": int(image_id), "category_id": 1, "segmentation": encode_mask(mask),
            "area": int(np.count_nonzero(mask)), "bbox": mask_bbox(mask), "iscrowd": 0,
            "keypoints": [round(float(u), 2), round(float(v), 2), int(vis)], "num_keypoints": int(vis > 0), **extra}
