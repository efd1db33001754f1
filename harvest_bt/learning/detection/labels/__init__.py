"""The labels users have, read as this project's COCO (docs/design.md §12).

A grower's photographs come labelled by whatever tool was at hand: boxes from CVAT, Label Studio or
Roboflow in COCO, a YOLO set from Ultralytics or one of those tools, Pascal VOC XML from LabelImg.
:func:`load_labels` reads each into the :class:`~harvest_bt.learning.detection.coco.CocoSet` that
:func:`~harvest_bt.learning.detection.coco.load_coco` returns, so training, evaluation, splits and
``convert-labels`` take them unchanged:

- COCO (:mod:`.coco_tools`): boxes, masks, keypoints; the tools' quirks undone;
- YOLO (:mod:`.yolo`, :mod:`.yolo_layouts`, :mod:`.yolo_rows`): detect, segment and pose rows;
  Ultralytics' data.yaml, CVAT's YOLO 1.1, Label Studio's export;
- Pascal VOC (:mod:`.voc`): boxes with their ``difficult`` and ``truncated`` flags.

**Conventions.** What is read is in this project's COCO conventions: boxes and polygons continuous
(pixel i spans [i, i+1); YOLO's scale by the image size, VOC's 1-based inclusive corners shift by
one), keypoints pixel indices (pixel i centred at u = i: YOLO's continuous ones move by −0.5 px;
COCO's are taken as written). A box without a mask is a box-only fruit (``has_mask`` False).

**Classes.** Every class of the file counts as fruit unless ``classes`` names those that do
(:mod:`.classes`); the set has the one class ``fruit``.

**Errors.** Input that cannot be used is a :class:`~harvest_bt.learning.detection.coco.CocoError` of
one line naming the file, the entry (a line of a ``.txt``, an annotation id of a ``.json``, an object
of a ``.xml``) and what is wrong — never a traceback.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from ..coco import CocoSet
from .coco_tools import read_coco_labels
from .detect import FORMATS, detect_format
from .shared import fail
from .voc import read_voc_labels
from .yolo import read_yolo_labels

__all__ = ["FORMATS", "detect_format", "load_labels"]

_READERS = {"coco": read_coco_labels, "yolo": read_yolo_labels, "voc": read_voc_labels}


def load_labels(source: str | Path, images: str | Path | None = None, *, format: str = "auto",
                split: str | None = None, classes: Iterable[str] | None = None,
                allow_missing_keypoints: bool = True) -> CocoSet:
    """The labels at ``source`` as a :class:`CocoSet`.

    ``images``: the folder the labels' image names are relative to (default: where the format keeps
    them). ``format``: ``"auto"`` (from the path: :func:`detect_format`) or one of :data:`FORMATS`.
    ``split``: which split of a set that has several (an Ultralytics data.yaml's ``train``/``val``/
    ``test``, a CVAT YOLO export's subset, a Roboflow export's folder, a VOC ``ImageSets/Main`` list);
    a set of several splits and no ``split`` is an error. ``classes``: the class names that count as
    fruit (default: all). ``allow_missing_keypoints``: keep fruits with a mask and no harvest point
    for the mask and box losses (else an error naming the first); a box-only fruit needs none.
    """
    source = Path(source)
    if format != "auto" and format not in FORMATS:
        raise fail(source, f"format {format!r}: expected auto or one of {', '.join(FORMATS)}")
    if not source.exists():
        raise fail(source, "no such file or folder")
    chosen = detect_format(source) if format == "auto" else format
    return _READERS[chosen](source, Path(images) if images is not None else None, split,
                            list(classes) if classes is not None else None, allow_missing_keypoints)
