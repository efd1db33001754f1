"""Which labelled fruits an evaluation counts, and how big each is in the camera's frame
(``eval-detector``; docs/design.md §12).

COCO's conventions, as pycocotools applies them:

- a **crowd** box (``iscrowd`` 1) is a region, not a fruit: a detection inside it (intersection over
  the detection's own area ≥ the IoU threshold) is neither right nor wrong, and it is never missed;
- an **ignored** fruit (COCO's ``ignore``, as a fruit outside an area range is): a detection that
  matches it (IoU ≥ the threshold, and no counted fruit is left for it) is neither right nor wrong,
  and it is never missed. Ignored here: Pascal VOC's ``difficult`` objects (VOC's own rule);
  boxes the set itself flags ``sliver`` (too thin to be a fruit one could label); fruits whose
  shorter side in the camera frame is under ``min_size`` px (0, the default: none, as COCO counts
  every labelled object);
  and, with ``ignore_truncated``, fruits cut by the photo's border (flagged ``truncated`` or
  ``truncated_by_crop`` by the set: a fruit cut by the camera's border is still one to find, so they
  count by default).

A fruit's **size** is the square root of its box's area in the camera frame's pixels (the photo's
box times the fit's scale), the measure the size bins (:data:`SIZE_BINS`) use.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .coco import CocoAnnotation, CocoImage

#: size bins (px, √(box area) in the camera frame): [lo, hi)
SIZE_BINS = ((0.0, 16.0), (16.0, 32.0), (32.0, 64.0), (64.0, 128.0), (128.0, math.inf))


@dataclass(frozen=True)
class CountingRules:
    """What is left out of the figures (module doc)."""

    min_size: float = 0.0
    ignore_truncated: bool = False

    def __post_init__(self) -> None:
        if not (isinstance(self.min_size, (int, float)) and math.isfinite(self.min_size) and self.min_size >= 0):
            raise ValueError(f"--min-size must be a number of pixels ≥ 0, got {self.min_size!r}")

    def why_ignored(self, ann: CocoAnnotation, image: CocoImage, scale: float) -> str | None:
        """Why ``ann`` is not counted ("crowd", "difficult", "sliver", "small", "truncated"), or None
        when it is. ``scale``: camera-frame pixels per photo pixel."""
        if ann.is_crowd:
            return "crowd"
        attributes = {**(ann.extra.get("attributes") or {}), **ann.extra}
        if attributes.get("difficult"):
            return "difficult"
        x, y, w, h = ann.box(image.height, image.width)
        if attributes.get("sliver"):
            return "sliver"
        if min(w, h) * scale < self.min_size:
            return "small"
        if self.ignore_truncated and (attributes.get("truncated") or attributes.get("truncated_by_crop")):
            return "truncated"
        return None


def box_size(box_xywh: list[float], scale: float) -> float:
    """√(box area) in camera-frame pixels."""
    return math.sqrt(max(0.0, box_xywh[2]) * max(0.0, box_xywh[3])) * scale


def size_bin(size: float) -> int:
    return next(i for i, (lo, hi) in enumerate(SIZE_BINS) if lo <= size < hi)


def size_label(i: int) -> str:
    lo, hi = SIZE_BINS[i]
    return f"[{lo:.0f}, {hi:.0f})" if math.isfinite(hi) else f"≥ {lo:.0f}"
