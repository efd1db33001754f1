"""How good a detector is, on labelled frames: rendered ones with masks, harvest points and depth,
or real photographs with boxes only (``eval-detector``; docs/design.md §12).

A photograph of another size than the camera's frame is first fitted into it (:mod:`.fitting`:
letterbox, tiles or as it is) and the detections mapped back to its pixels. Which labelled fruits
count, and their sizes in the camera frame, follow COCO's conventions (:mod:`.labelled`).

- **Box AP and AP50** (always) and **mask AP and AP50** (when every fruit is labelled with a mask)
  by pycocotools' COCOeval (AP averaged over IoU .50:.95, and at .50), over every prediction the
  network keeps (score ≥ its ``score_threshold``), overall and per size bin (:mod:`.average_precision`).
- **Matching**: predictions by falling score, each taking the unmatched counted fruit it overlaps
  most, with IoU ≥ 0.5 — the masks' IoU for a fruit labelled with a mask, the boxes' for a box-only
  one; a prediction left over that matches an ignored fruit (or lies in a crowd region) is not
  counted either way.
- **Recall at c_min**: counted fruits matched by a prediction scoring ≥ c_min; **precision at
  c_min**: counted predictions scoring ≥ c_min that match a fruit; both per size bin too (a
  prediction's size is its box's).
- **Harvest-point error in pixels**: the distance from the matched prediction's keypoint to the
  labelled one, over fruits whose harvest point is labelled (visibility 1 or 2).
- **In millimetres** (frames with depth and intrinsics): the predicted detection goes through
  eq. (5)–(6) exactly as the tree's BuildCandidates does it
  (:func:`~harvest_bt.method.candidates.build_candidates`) and its 3-D point is compared with the
  annotated one (``harvest_point_camera`` when the file has it, else the annotated keypoint put
  through the same eq. (5)–(6) with the annotated mask). A fruit eq. (5) drops (no depth-consistent
  pixel) has no 3-D error; the share kept is reported.

The fruit figures are also given per occlusion bin (Table II's φ bins, φ of the annotation: the
file's ``occlusion``, else eq. (7) from the annotated masks and the depth) where φ is known.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Collection
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from harvest_bt.method.candidates import build_candidates
from harvest_bt.method.occlusion import occlusion_index
from harvest_bt.method.params import PERCEPTION
from harvest_bt.method.perception import mask_median_depth
from harvest_bt.metrics import PHI_BINS, phi_bin
from harvest_bt.types import Detection, RGBDFrame

from .average_precision import average_precision, rle, xywh
from .coco import CocoImage, CocoSet
from .data import read_rgb
from .fitting import Fit, detect, detection_box
from .labelled import SIZE_BINS, CountingRules, box_size, size_bin

MATCH_IOU = 0.5


@dataclass
class FruitResult:
    """One counted fruit after matching: φ, size (camera-frame px), matched score (None: missed),
    pixel and 3-D errors."""

    image_id: int
    phi: float | None
    score: float | None
    px_error: float | None
    mm_error: float | None
    kept_3d: bool | None
    size: float | None = None


@dataclass
class FrameVerdict:
    """What the matching made of one frame, for its overlay: per labelled fruit the matched
    prediction's index, None (missed) or why it is ignored; per prediction "match", "false" or
    "ignored"."""

    fruits: list[int | str | None]
    predictions: list[str]


@dataclass
class DetectorEvaluation:
    """Everything :func:`evaluate_detector` measured; :meth:`summary` is the JSON report."""

    fruits: list[FruitResult] = field(default_factory=list)
    results: list[dict[str, Any]] = field(default_factory=list)
    predictions_above: int = 0
    predictions_matched_above: int = 0
    predictions_by_size: list[list[int]] = field(default_factory=lambda: [[0, 0] for _ in SIZE_BINS])
    ignored: dict[str, int] = field(default_factory=dict)
    images: int = 0
    wall_s: float = 0.0
    inference_s: float = 0.0
    mask_ap: float | None = None
    mask_ap50: float | None = None
    box: dict[str, Any] = field(default_factory=dict)
    c_min: float = PERCEPTION.c_min
    fit: Fit | None = None
    rules: CountingRules = field(default_factory=CountingRules)

    def summary(self) -> dict[str, Any]:
        out = {"images": self.images, "fruits": len(self.fruits), "ignored": dict(sorted(self.ignored.items())),
               "box_ap": self.box.get("ap"), "box_ap50": self.box.get("ap50"),
               "mask_ap": self.mask_ap, "mask_ap50": self.mask_ap50,
               "c_min": self.c_min,
               "precision_at_c_min": (self.predictions_matched_above / self.predictions_above
                                      if self.predictions_above else None),
               "inference_ms_per_frame": 1000.0 * self.inference_s / self.images if self.images else None,
               "fit": None if self.fit is None else {"mode": self.fit.mode, "frame": list(self.fit.frame)},
               "min_size": self.rules.min_size, "ignore_truncated": self.rules.ignore_truncated,
               **_fruit_figures(self.fruits, self.c_min)}
        out["phi_bins"] = []
        for i, (lo, hi) in enumerate(PHI_BINS):
            group = [f for f in self.fruits if f.phi is not None and phi_bin(f.phi) == i]
            out["phi_bins"].append({"phi": [lo, hi], **_fruit_figures(group, self.c_min)})
        heavy = [f for f in self.fruits if f.phi is not None and f.phi >= 0.5]
        out["phi_at_least_0.5"] = _fruit_figures(heavy, self.c_min)
        by_size_ap = self.box.get("by_size") or [{} for _ in SIZE_BINS]
        out["size_bins"] = []
        for i, (lo, hi) in enumerate(SIZE_BINS):
            group = [f for f in self.fruits if f.size is not None and size_bin(f.size) == i]
            above, matched = self.predictions_by_size[i]
            out["size_bins"].append({"size_px": [lo, hi if np.isfinite(hi) else None],
                                     "box_ap": by_size_ap[i].get("ap"), "box_ap50": by_size_ap[i].get("ap50"),
                                     "predictions_at_c_min": above,
                                     "precision_at_c_min": matched / above if above else None,
                                     **_fruit_figures(group, self.c_min)})
        return out


def _fruit_figures(fruits: list[FruitResult], c_min: float) -> dict[str, Any]:
    px = [f.px_error for f in fruits if f.px_error is not None]
    mm = [f.mm_error for f in fruits if f.mm_error is not None]
    kept = [f.kept_3d for f in fruits if f.kept_3d is not None]

    def q(values, p):
        return float(np.percentile(values, p)) if values else None

    return {"n": len(fruits),
            "recall_at_c_min": (sum(1 for f in fruits if f.score is not None and f.score >= c_min) / len(fruits)
                                if fruits else None),
            "hp_error_px_median": q(px, 50), "hp_error_px_p90": q(px, 90), "hp_error_px_n": len(px),
            "hp_error_mm_median": q(mm, 50), "hp_error_mm_p90": q(mm, 90), "hp_error_mm_n": len(mm),
            "kept_by_eq5": sum(kept) / len(kept) if kept else None}


def _iou_matrix(gt: list[np.ndarray], pred: list[np.ndarray]) -> np.ndarray:
    if not gt or not pred:
        return np.zeros((len(gt), len(pred)))
    g = np.stack([m.ravel() for m in gt]).astype(np.float32)
    p = np.stack([m.ravel() for m in pred]).astype(np.float32)
    inter = g @ p.T
    union = g.sum(1)[:, None] + p.sum(1)[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1), 0.0)


def box_iou(gt_xyxy: np.ndarray, pred_xyxy: np.ndarray, crowd: np.ndarray | None = None) -> np.ndarray:
    """IoU of every (fruit, prediction) box pair, x0 y0 x1 y1; for a crowd fruit the intersection
    over the prediction's area (COCO's rule for crowd regions)."""
    g, p = np.asarray(gt_xyxy, float).reshape(-1, 4), np.asarray(pred_xyxy, float).reshape(-1, 4)
    iw = np.clip(np.minimum(g[:, None, 2], p[None, :, 2]) - np.maximum(g[:, None, 0], p[None, :, 0]), 0, None)
    ih = np.clip(np.minimum(g[:, None, 3], p[None, :, 3]) - np.maximum(g[:, None, 1], p[None, :, 1]), 0, None)
    inter = iw * ih
    area_g = ((g[:, 2] - g[:, 0]) * (g[:, 3] - g[:, 1]))[:, None]
    area_p = ((p[:, 2] - p[:, 0]) * (p[:, 3] - p[:, 1]))[None, :]
    union = area_g + area_p - inter
    if crowd is not None and len(g):
        union = np.where(np.asarray(crowd, bool)[:, None], np.broadcast_to(area_p, union.shape), union)
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


def match(gt_masks: list[np.ndarray], detections: list[Detection], iou: float = MATCH_IOU) -> dict[int, int]:
    """Annotated fruit index → prediction index by the masks' IoU (:func:`match_ious`)."""
    return match_ious(_iou_matrix(gt_masks, [d.mask for d in detections]), [d.confidence for d in detections], iou)


def match_ious(ious: np.ndarray, scores: list[float], iou: float = MATCH_IOU) -> dict[int, int]:
    """Fruit index → prediction index: predictions by falling score, each taking the unmatched fruit
    it overlaps most (IoU ≥ ``iou``), from a fruits × predictions IoU matrix."""
    pairs: dict[int, int] = {}
    for j in np.argsort([-s for s in scores], kind="stable"):
        if ious.shape[0] == 0:
            break
        col = ious[:, j].copy()
        col[list(pairs)] = -1.0
        i = int(np.argmax(col))
        if col[i] >= iou:
            pairs[i] = int(j)
    return pairs


def _frame(image: CocoImage) -> RGBDFrame | None:
    """The image's depth frame (depth in m, K) when the file gives depth and intrinsics."""
    import cv2

    path, K = image.depth_path(), image.extra.get("intrinsics")
    if path is None or K is None:
        return None
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None:
        return None
    depth = raw.astype(np.float32) * np.float32(image.extra.get("depth_scale", 0.001))
    Km = np.array([[K["fx"], 0.0, K["cx"]], [0.0, K["fy"], K["cy"]], [0.0, 0.0, 1.0]])
    return RGBDFrame(rgb=np.zeros((1, 1, 3), np.uint8), depth=depth, K=Km)


def _point_3d(frame: RGBDFrame, detection: Detection, others: list[Detection]) -> np.ndarray | None:
    """P_C of ``detection`` by eq. (5)–(6) as BuildCandidates computes it (None: dropped)."""
    kept = build_candidates(frame, [detection] + others, np.eye(4), c_min=0.0, compute_occlusion=False)
    for c in kept:
        if c.detection is detection:
            return c.P_C
    return None


def fit_scale(image: CocoImage, fit: Fit | None) -> float:
    """Camera-frame pixels per photo pixel under ``fit`` (1 for tiles or the photo as it is)."""
    if fit is None or fit.mode != "letterbox":
        return 1.0
    return min(fit.frame[0] / image.width, fit.frame[1] / image.height)


def evaluate_detector(model, data: CocoSet, c_min: float = PERCEPTION.c_min, max_images: int | None = None,
                      progress: bool = False, keep_predictions: bool | Collection[int] = False,
                      fit: Fit | None = None, rules: CountingRules | None = None,
                      on_frame: Callable[[CocoImage, np.ndarray, list[Detection], FrameVerdict], None] | None = None,
                      ) -> tuple[DetectorEvaluation, list]:
    """Run ``model`` on ``data``'s images (the first ``max_images``), each fitted into the camera
    frame by ``fit`` (None: as it is), and measure it (module doc). ``on_frame(image, rgb,
    detections, verdict)`` is called per frame (the overlays). Returns the evaluation and the
    [(image, detections)] of the frames ``keep_predictions`` names (True: all), for the figure."""
    from tqdm import tqdm

    images = data.images[:max_images] if max_images else data.images
    fit = fit or Fit("none")
    ev = DetectorEvaluation(c_min=c_min, fit=fit, rules=rules or CountingRules())
    kept_predictions = []
    gt_images, gt_anns = [], []
    with_masks = all(a.has_mask for im in images for a in im.annotations)
    start = time.perf_counter()
    for index, image in enumerate(tqdm(images, desc="eval-detector", unit="frame", disable=not progress,
                                       dynamic_ncols=True)):
        rgb = read_rgb(image)
        t = time.perf_counter()
        detections = detect(model, rgb, fit)
        ev.inference_s += time.perf_counter() - t
        ev.images += 1
        if keep_predictions is True or (keep_predictions and index in keep_predictions):
            kept_predictions.append((image, detections))
        scale = fit_scale(image, fit)
        verdict = _measure(ev, image, detections, scale, with_masks)
        gt_images.append({"id": image.id, "width": image.width, "height": image.height, "file_name": image.path.name})
        for k, ann in enumerate(image.annotations):
            box = ann.box(image.height, image.width)
            record = {"id": len(gt_anns) + 1, "image_id": image.id, "category_id": 1, "bbox": box,
                      "area": box[2] * box[3], "iscrowd": int(ann.is_crowd),
                      "ignore_region": isinstance(verdict.fruits[k], str) and not ann.is_crowd}
            if with_masks:
                mask = ann.mask(image.height, image.width)
                record.update(segmentation=rle(mask), area=float(mask.sum()))
            gt_anns.append(record)
        ev.results.extend(result_records(image, detections))
        if on_frame is not None:
            on_frame(image, rgb, detections, verdict)
    ev.wall_s = time.perf_counter() - start
    scales = {im.id: fit_scale(im, fit) for im in images}
    ev.box = average_precision(gt_images, [{k: v for k, v in a.items() if k != "segmentation"} for a in gt_anns],
                               [_only(r, "bbox") for r in ev.results], "bbox", scales, by_size=True)
    if with_masks:
        masks = average_precision(gt_images, gt_anns, [_only(r, "segmentation") for r in ev.results], "segm", scales)
        ev.mask_ap, ev.mask_ap50 = masks["ap"], masks["ap50"]
    return ev, kept_predictions


def result_records(image: CocoImage, detections: list[Detection]) -> list[dict[str, Any]]:
    """``detections`` on ``image`` as COCO result records (``predictions.json``): box [x, y, w, h]
    (pixel edges), score, the harvest point as a keypoint [u, v, 2] (pixel index, as :mod:`.coco`)
    and the mask as compressed RLE (``counts`` a str), all in the photograph's pixels."""
    records = []
    for det in detections:
        encoded = rle(det.mask)
        records.append({"image_id": image.id, "category_id": 1,
                        "bbox": xywh(detection_box(det)), "score": float(det.confidence),
                        "keypoints": [float(det.u[0]), float(det.u[1]), 2],
                        "segmentation": {"size": encoded["size"], "counts": encoded["counts"].decode("ascii")}})
    return records


def _only(record: dict[str, Any], geometry: str) -> dict[str, Any]:
    """A result record with one geometry (pycocotools' ``loadRes`` takes a record's area from its
    box when it has one)."""
    return {"image_id": record["image_id"], "category_id": 1, "score": record["score"], geometry: record[geometry]}


def _measure(ev: DetectorEvaluation, image: CocoImage, detections: list[Detection], scale: float,
             with_masks: bool) -> FrameVerdict:
    """Match one frame's predictions to its fruits and add what they show to ``ev``."""
    reasons = [ev.rules.why_ignored(a, image, scale) for a in image.annotations]
    for r in reasons:
        if r is not None:
            ev.ignored[r] = ev.ignored.get(r, 0) + 1
    counted = [k for k, r in enumerate(reasons) if r is None]
    ignored = [k for k, r in enumerate(reasons) if r is not None]
    anns = image.annotations
    boxes = [np.array(_xyxy(a.box(image.height, image.width))) for a in anns]
    pred_boxes = np.array([detection_box(d) for d in detections]).reshape(-1, 4)
    gt_masks = {k: anns[k].mask(image.height, image.width) for k in range(len(anns)) if anns[k].has_mask}

    def ious(indices: list[int]) -> np.ndarray:
        out = box_iou(np.array([boxes[k] for k in indices]).reshape(-1, 4), pred_boxes,
                      crowd=np.array([anns[k].is_crowd for k in indices], bool))
        masked = [row for row, k in enumerate(indices) if k in gt_masks and not anns[k].is_crowd]
        if masked and detections:
            out[masked] = _iou_matrix([gt_masks[indices[row]] for row in masked], [d.mask for d in detections])
        return out

    scores = [d.confidence for d in detections]
    pairs = match_ious(ious(counted), scores)                     # counted row → prediction
    matched_predictions = set(pairs.values())
    left = [j for j in range(len(detections)) if j not in matched_predictions]
    ignored_predictions: set[int] = set()
    if ignored and left:
        ig = ious(ignored)[:, left]
        ignored_predictions = {left[c] for c in range(len(left)) if (ig[:, c] >= MATCH_IOU).any()}
    verdict_predictions = ["match" if j in matched_predictions else "ignored" if j in ignored_predictions else "false"
                           for j in range(len(detections))]
    for j, det in enumerate(detections):
        if det.confidence >= ev.c_min and verdict_predictions[j] != "ignored":
            ev.predictions_above += 1
            ev.predictions_matched_above += int(verdict_predictions[j] == "match")
            b = ev.predictions_by_size[size_bin(box_size(xywh(pred_boxes[j]), scale))]
            b[0] += 1
            b[1] += int(verdict_predictions[j] == "match")
    frame = _frame(image)
    truth_dets = gt_dets([gt_masks[k] for k in counted], [anns[k] for k in counted]) if with_masks else []
    verdict_fruits: list[int | str | None] = list(reasons)
    for row, k in enumerate(counted):
        ann = anns[k]
        det = detections[pairs[row]] if row in pairs else None
        verdict_fruits[k] = pairs.get(row)
        phi = ann.extra.get("occlusion")
        if phi is None and frame is not None and with_masks:
            phi = _phi([gt_masks[c] for c in counted], row, frame.depth)
        px = mm = kept = None
        if det is not None and ann.keypoint is not None and ann.keypoint[2] > 0:
            px = float(np.hypot(det.u[0] - ann.keypoint[0], det.u[1] - ann.keypoint[1]))
            if frame is not None and ann.has_mask:
                truth = _true_point(frame, ann, gt_masks[k], [d for c, d in enumerate(truth_dets) if c != row])
                estimate = _point_3d(frame, det, [d for d in detections if d is not det])
                kept = estimate is not None
                if estimate is not None and truth is not None:
                    mm = 1000.0 * float(np.linalg.norm(estimate - truth))
        ev.fruits.append(FruitResult(image.id, None if phi is None else float(phi),
                                     None if det is None else det.confidence, px, mm, kept,
                                     box_size(ann.box(image.height, image.width), scale)))
    return FrameVerdict(verdict_fruits, verdict_predictions)


def _xyxy(box_xywh: list[float]) -> list[float]:
    x, y, w, h = box_xywh
    return [x, y, x + w, y + h]


def gt_dets(gt_masks: list[np.ndarray], anns) -> list[Detection]:
    """The annotated fruits as detections (the occluders eq. (5)–(7) see beside a fruit)."""
    return [Detection(mask=m, u=np.array(a.keypoint[:2], float) if a.keypoint else np.zeros(2), confidence=1.0)
            for m, a in zip(gt_masks, anns)]


def _true_point(frame: RGBDFrame, ann, mask: np.ndarray, others: list[Detection]) -> np.ndarray | None:
    """The annotated 3-D harvest point (camera frame, m)."""
    given = ann.extra.get("harvest_point_camera")
    if given is not None:
        return np.asarray(given, float)
    det = Detection(mask=mask, u=np.array(ann.keypoint[:2], float), confidence=1.0)
    return _point_3d(frame, det, others)


def _phi(masks: list[np.ndarray], i: int, depth: np.ndarray) -> float | None:
    z = mask_median_depth(depth, masks[i])
    if z is None:
        return None
    return float(occlusion_index(masks[i], [m for k, m in enumerate(masks) if k != i], depth, z))
