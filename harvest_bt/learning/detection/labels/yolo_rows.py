"""One YOLO label file (``<image>.txt``) read into fruits, in pixels of its image.

A row is ``class`` then coordinates normalised by the image's width (x) and height (y), in [0, 1]:

- **detect** ``cls cx cy w h``: a box (centre and size) → a box-only label, COCO ``[x, y, w, h]`` =
  ``[(cx − w/2)·W, (cy − h/2)·H, w·W, h·H]``;
- **segment** ``cls x1 y1 x2 y2 x3 y3 …`` (three points or more): a polygon → the fruit's mask (COCO
  polygon ``[x·W, y·H, …]``), its box the polygon's extent;
- **pose** ``cls cx cy w h kx ky [v]``, when the data.yaml says ``kpt_shape: [1, 2]`` or ``[1, 3]``:
  a box-only label with the harvest point (every row of a pose set has this form).

Boxes and polygons are continuous in YOLO as in COCO (pixel i spans [i, i+1)): they only scale.
**Keypoints** are continuous in YOLO too, but this project's COCO keypoints are pixel indices (pixel
i centred at u = i; :mod:`..coco`), so the harvest point is ``u = kx·W − 0.5``, ``v = ky·H − 0.5``:
``kx = 0.5`` on a 640-px-wide image is u = 319.5, the boundary between pixels 319 and 320. Its
visibility is the row's ``v`` (COCO's and Ultralytics': 2 visible, 1 labelled but hidden, 0 not
labelled); with ``[1, 2]`` a point at (0, 0) is not labelled (Ultralytics' rule) and any other is
visible. A point that is not labelled is (0, 0, 0), as in :mod:`..coco`.

An empty file, or none, is an image without fruits. A row that cannot be read — not numbers, a class
the set does not have, coordinates outside [0, 1], a box or polygon of no size, the wrong number of
values — is an error naming the file and the line.
"""

from __future__ import annotations

import math
from pathlib import Path

from harvest_bt.detection.model import KEYPOINT

from ..coco import CocoAnnotation
from .classes import ClassChoice
from .shared import fail


def read_rows(path: Path, height: int, width: int, choice: ClassChoice, kpt_shape: tuple[int, int] | None,
              allow_missing_keypoints: bool, first_id: int) -> list[CocoAnnotation]:
    """The fruits of label file ``path`` (module doc) on an image of ``height`` × ``width`` px, of the
    classes ``choice`` counts, numbered from ``first_id``. A polygon fruit has no harvest point: an
    error unless ``allow_missing_keypoints``."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise fail(path, f"cannot be read ({e})") from None
    fruits = []
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        where = f"line {n}"
        try:
            values = [float(v) for v in line.split()]
        except ValueError:
            raise fail(path, f"{where}: not numbers: {line.strip()[:60]!r}") from None
        if not all(math.isfinite(v) for v in values):
            raise fail(path, f"{where}: not finite numbers: {line.strip()[:60]!r}")
        cls = values[0]
        if cls != int(cls) or int(cls) not in choice.names:
            raise fail(path, f"{where}: class {values[0]:g} is not one of the set's {len(choice.names)} classes "
                             f"(0 to {len(choice.names) - 1})")
        segmentation, box, keypoint = _shape(path, where, values[1:], height, width, kpt_shape)
        if int(cls) not in choice.chosen:
            continue
        if segmentation is not None and keypoint is None and not allow_missing_keypoints:
            raise fail(path, f"{where}: fruit without a {KEYPOINT} keypoint (a polygon row has none; allow "
                             "fruits without one to train the mask and box only: --allow-missing-keypoints)")
        fruits.append(CocoAnnotation(first_id + len(fruits), segmentation, box, keypoint, choice.label(int(cls))))
    return fruits


def _shape(path: Path, where: str, coords: list[float], height: int, width: int,
           kpt_shape: tuple[int, int] | None) -> tuple[list[list[float]] | None, list[float], tuple[float, float, int] | None]:
    """(polygon or None, box [x, y, w, h], keypoint or None) of one row's coordinates, in pixels."""
    if kpt_shape is not None:
        dims = kpt_shape[1]
        if len(coords) != 4 + dims:
            raise fail(path, f"{where}: expected {5 + dims} values (class cx cy w h kx ky{' v' if dims == 3 else ''}, "
                             f"kpt_shape {list(kpt_shape)}), got {len(coords) + 1}")
        _normalised(path, where, coords[:6])
        return None, _box(path, where, coords[:4], height, width), _keypoint(path, where, coords[4:], height, width)
    if len(coords) == 4:
        _normalised(path, where, coords)
        return None, _box(path, where, coords, height, width), None
    if len(coords) >= 6 and len(coords) % 2 == 0:
        _normalised(path, where, coords)
        xs, ys = [x * width for x in coords[0::2]], [y * height for y in coords[1::2]]
        area = abs(sum(xs[i - 1] * ys[i] - xs[i] * ys[i - 1] for i in range(len(xs)))) / 2  # the shoelace
        if area <= 0:
            raise fail(path, f"{where}: the polygon has no area")
        box = [min(xs), min(ys), max(xs) - min(xs), max(ys) - min(ys)]
        return [[v for xy in zip(xs, ys) for v in xy]], box, None
    raise fail(path, f"{where}: expected 5 values (class cx cy w h) or a polygon (class x1 y1 x2 y2 x3 y3 …), "
                     f"got {len(coords) + 1}")


def _normalised(path: Path, where: str, coords: list[float]) -> None:
    bad = next((c for c in coords if not 0.0 <= c <= 1.0), None)
    if bad is not None:
        raise fail(path, f"{where}: coordinate {bad:g} is not normalised (YOLO's are in [0, 1], fractions of the image)")


def _box(path: Path, where: str, coords: list[float], height: int, width: int) -> list[float]:
    cx, cy, w, h = coords
    if w <= 0 or h <= 0:
        raise fail(path, f"{where}: a box of no size (w {w:g}, h {h:g})")
    return [(cx - w / 2) * width, (cy - h / 2) * height, w * width, h * height]


def _keypoint(path: Path, where: str, coords: list[float], height: int, width: int) -> tuple[float, float, int]:
    kx, ky = coords[:2]
    if len(coords) == 3:
        if coords[2] not in (0.0, 1.0, 2.0):
            raise fail(path, f"{where}: keypoint visibility {coords[2]:g} is not 0, 1 or 2")
        visibility = int(coords[2])
    else:
        visibility = 0 if kx == ky == 0 else 2
    if visibility == 0:
        return (0.0, 0.0, 0)
    return (kx * width - 0.5, ky * height - 0.5, visibility)
