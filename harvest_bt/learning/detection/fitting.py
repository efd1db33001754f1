"""Photographs of any size put into the camera's frame, and the detections brought back
(``eval-detector --fit``, ``prelabel``; docs/design.md §12).

The detector is trained on, and deployed with, the wrist camera's frame (640×480 for the shipped
one: its network's input size). A photograph of another size or shape is fitted into that frame the
way the driver would see it, and every detection is mapped back to the photograph's own pixels, so
that labels are compared where they were drawn:

- ``letterbox`` (the default): the whole photograph scaled to fit the frame, aspect kept, centred
  on a neutral grey (114, as YOLO pads) — one view, fruit made smaller or larger by the scale;
- ``tiles``: the photograph at its own scale cut into frame-sized tiles that overlap by at least
  ``overlap`` of a side (a photo smaller than the frame is one tile, padded); the pieces of fruit
  cut by a tile's inner edge are dropped where another tile sees the fruit, and the rest merged by
  box non-maximum suppression (IoU ``merge_iou``; :func:`merge_tiles`) — fruit keep their
  size in pixels, as a camera of that resolution would have seen them;
- ``none``: the photograph as it is (the network's own transform resizes it, aspect kept).

Mapping back follows the conventions of :mod:`.coco`: boxes in pixel edges scale as x' = (x − o)/s;
keypoints in the pixel-index convention (pixel i centred at u = i) as u' = (u + ½ − o)/s − ½;
masks are resized back with nearest-neighbour sampling.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from harvest_bt.types import Detection

#: how a photograph is put into the camera frame (module doc)
FIT_MODES = ("letterbox", "tiles", "none")
#: the grey a letterboxed or padded frame is filled with (YOLO's letterbox grey)
PAD_GREY = 114


@dataclass(frozen=True)
class Fit:
    """How to fit photographs into a ``frame`` (width, height) camera frame (module doc)."""

    mode: str = "letterbox"
    frame: tuple[int, int] = (640, 480)
    overlap: float = 0.2
    merge_iou: float = 0.5

    def __post_init__(self) -> None:
        if self.mode not in FIT_MODES:
            raise ValueError(f"fit: unknown mode {self.mode!r} (choose from {', '.join(FIT_MODES)})")
        if not (len(self.frame) == 2 and all(isinstance(v, int) and v >= 32 for v in self.frame)):
            raise ValueError(f"fit: the frame must be two whole numbers ≥ 32 (width, height), got {self.frame!r}")
        if not 0.0 <= self.overlap < 1.0:
            raise ValueError(f"fit: tile overlap must be in [0, 1), got {self.overlap!r}")
        if not 0.0 < self.merge_iou <= 1.0:
            raise ValueError(f"fit: merge IoU must be in (0, 1], got {self.merge_iou!r}")


@dataclass(frozen=True)
class View:
    """One frame cut from a photograph: frame pixel = photo pixel × ``scale`` (per axis) + ``offset``,
    where photo pixels run over ``width`` × ``height``."""

    rgb: np.ndarray
    scale: tuple[float, float]
    offset: tuple[float, float]
    width: int
    height: int

    def box_to_photo(self, box: np.ndarray) -> np.ndarray:
        (sx, sy), (ox, oy) = self.scale, self.offset
        out = np.array([(box[0] - ox) / sx, (box[1] - oy) / sy, (box[2] - ox) / sx, (box[3] - oy) / sy], float)
        return np.clip(out, 0.0, [self.width, self.height, self.width, self.height])

    def point_to_photo(self, u: np.ndarray) -> np.ndarray:
        (sx, sy), (ox, oy) = self.scale, self.offset
        return np.array([(u[0] + 0.5 - ox) / sx - 0.5, (u[1] + 0.5 - oy) / sy - 0.5], float)

    def mask_to_photo(self, mask: np.ndarray) -> np.ndarray:
        """A frame-sized bool mask as a photo-sized one (the parts over the padding dropped)."""
        import cv2

        (sx, sy), (ox, oy) = self.scale, self.offset
        if (sx, sy) == (1.0, 1.0):
            out = np.zeros((self.height, self.width), bool)
            x0, y0 = int(round(-ox)), int(round(-oy))
            h, w = mask.shape
            fy0, fx0 = max(0, -y0), max(0, -x0)
            py0, px0 = max(0, y0), max(0, x0)
            hh, ww = min(h - fy0, self.height - py0), min(w - fx0, self.width - px0)
            out[py0:py0 + hh, px0:px0 + ww] = mask[fy0:fy0 + hh, fx0:fx0 + ww]
            return out
        # photo pixel (i, j) samples the frame at its centre's image: x = (i + ½)·s + o − ½
        xs = ((np.arange(self.width) + 0.5) * sx + ox - 0.5).astype(np.float32)
        ys = ((np.arange(self.height) + 0.5) * sy + oy - 0.5).astype(np.float32)
        map_x, map_y = np.meshgrid(xs, ys)
        return cv2.remap(mask.astype(np.uint8), map_x, map_y, cv2.INTER_NEAREST, borderValue=0).astype(bool)

    def detection_to_photo(self, det: Detection) -> Detection:
        box = None if det.box is None else self.box_to_photo(np.asarray(det.box, float))
        return Detection(mask=self.mask_to_photo(det.mask), u=self.point_to_photo(np.asarray(det.u, float)),
                         confidence=det.confidence, source_id=det.source_id, box=box)


def views(rgb: np.ndarray, fit: Fit) -> list[View]:
    """The frames the detector sees of photograph ``rgb`` (uint8 H×W×3) under ``fit``."""
    import cv2

    h, w = rgb.shape[:2]
    fw, fh = fit.frame
    if fit.mode == "none" or (fit.mode == "letterbox" and (w, h) == (fw, fh)):
        return [View(rgb, (1.0, 1.0), (0.0, 0.0), w, h)]
    if fit.mode == "letterbox":
        s = min(fw / w, fh / h)
        nw, nh = max(1, int(round(w * s))), max(1, int(round(h * s)))
        ox, oy = (fw - nw) // 2, (fh - nh) // 2
        canvas = np.full((fh, fw, 3), PAD_GREY, np.uint8)
        interpolation = cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR
        canvas[oy:oy + nh, ox:ox + nw] = cv2.resize(rgb, (nw, nh), interpolation=interpolation)
        return [View(canvas, (nw / w, nh / h), (float(ox), float(oy)), w, h)]
    out = []
    for y0 in _starts(h, fh, fit.overlap):
        for x0 in _starts(w, fw, fit.overlap):
            tile = np.full((fh, fw, 3), PAD_GREY, np.uint8)
            part = rgb[y0:y0 + fh, x0:x0 + fw]
            tile[:part.shape[0], :part.shape[1]] = part
            out.append(View(tile, (1.0, 1.0), (float(-x0), float(-y0)), w, h))
    return out


def _starts(length: int, size: int, overlap: float) -> list[int]:
    """Tile origins along one side: evenly spread, the first at 0 and the last flush with the end,
    neighbours sharing at least ``overlap`` of a tile."""
    if length <= size:
        return [0]
    step = size * (1.0 - overlap)
    n = int(np.ceil((length - size) / step)) + 1
    return [int(round(v)) for v in np.linspace(0, length - size, n)]


def detect(model: Any, rgb: np.ndarray, fit: Fit, predict: Callable[[Any, np.ndarray], list[Detection]] | None = None,
           ) -> list[Detection]:
    """The detections of ``model`` on photograph ``rgb`` in the photo's own pixels, highest score
    first: each view run through ``predict`` (default :func:`~harvest_bt.detection.inference.predict`),
    mapped back, and with several tiles merged (:func:`merge_tiles`)."""
    if predict is None:
        from harvest_bt.detection.inference import predict
    found: list[tuple[Detection, View]] = []
    for view in views(rgb, fit):
        found.extend((view.detection_to_photo(d), view) for d in predict(model, view.rgb))
    if fit.mode == "tiles" and len(found) > 1:
        detections = merge_tiles(found, fit)
    else:
        detections = [d for d, _ in found]
    return sorted(detections, key=lambda d: -d.confidence)


def merge_tiles(found: list[tuple[Detection, View]], fit: Fit) -> list[Detection]:
    """One detection per fruit from overlapping tiles. A fruit cut by a tile's inner edge (one that
    is not the photo's border) comes back as a piece, whose box overlaps the whole fruit's by far less
    than IoU 0.5, so NMS alone keeps both: a detection touching an inner edge is dropped when another
    tile's detection covers half of it or more (the tiles overlap by ``fit.overlap``, so a fruit
    smaller than the overlap is whole in some tile); the rest go through box NMS at ``fit.merge_iou``."""
    boxes = np.stack([detection_box(d) for d, _ in found])
    areas = np.maximum((boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1]), 1e-9)
    keep = []
    for i, (det, view) in enumerate(found):
        if _touches_inner_edge(boxes[i], view, fit.frame):
            x0 = np.maximum(boxes[i, 0], boxes[:, 0])
            y0 = np.maximum(boxes[i, 1], boxes[:, 1])
            x1 = np.minimum(boxes[i, 2], boxes[:, 2])
            y1 = np.minimum(boxes[i, 3], boxes[:, 3])
            covered = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None) / areas[i]
            if any(covered[j] >= 0.5 and found[j][1] is not view for j in range(len(found))):
                continue
        keep.append(det)
    return merge(keep, fit.merge_iou) if len(keep) > 1 else keep


def _touches_inner_edge(box: np.ndarray, view: View, frame: tuple[int, int], margin: float = 1.0) -> bool:
    """Whether ``box`` (photo px) reaches an edge of ``view``'s tile that lies inside the photo."""
    x0, y0 = -view.offset[0], -view.offset[1]
    x1, y1 = x0 + frame[0], y0 + frame[1]
    return bool((x0 > 0 and box[0] <= x0 + margin) or (y0 > 0 and box[1] <= y0 + margin)
                or (x1 < view.width and box[2] >= x1 - margin) or (y1 < view.height and box[3] >= y1 - margin))


def detection_box(det: Detection) -> np.ndarray:
    """The detection's box (x0, y0, x1, y1, pixel edges): its own, else its mask's extent."""
    if det.box is not None:
        return np.asarray(det.box, float)
    rows, cols = np.flatnonzero(det.mask.any(axis=1)), np.flatnonzero(det.mask.any(axis=0))
    if not len(rows):
        return np.zeros(4)
    return np.array([cols[0], rows[0], cols[-1] + 1, rows[-1] + 1], float)


def merge(detections: list[Detection], iou: float) -> list[Detection]:
    """Box non-maximum suppression over detections from overlapping tiles (torchvision's ``nms``)."""
    import torch
    from torchvision.ops import nms

    boxes = torch.tensor(np.stack([detection_box(d) for d in detections]), dtype=torch.float32)
    scores = torch.tensor([d.confidence for d in detections], dtype=torch.float32)
    keep = nms(boxes, scores, iou).tolist()
    return [detections[i] for i in keep]
