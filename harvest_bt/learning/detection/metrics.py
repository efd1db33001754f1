"""How good a detector is, on annotated frames (``eval-detector``; docs/design.md §12).

- **Mask AP and AP50** by pycocotools' COCOeval (``segm``: AP averaged over IoU .50:.95, and at .50),
  over every prediction the network keeps (score ≥ its ``score_threshold``).
- **Harvest-point error in pixels**: each annotated fruit is matched to the highest-scoring
  prediction whose mask overlaps it with IoU ≥ 0.5 (greedy, one prediction per fruit); the error is
  the distance from the predicted keypoint to the annotated one, over fruits whose harvest point is
  labelled (visibility 1 or 2).
- **In millimetres**: the predicted detection goes through eq. (5)–(6) exactly as the tree's
  BuildCandidates does it (:func:`~harvest_bt.method.candidates.build_candidates`, with the frame's
  depth and intrinsics) and its 3-D point is compared with the annotated one (``harvest_point_camera``
  when the file has it, else the annotated keypoint put through the same eq. (5)–(6) with the
  annotated mask). A fruit eq. (5) drops (no depth-consistent pixel) has no 3-D error; the share kept
  is reported.
- **Recall at c_min**: annotated fruits matched by a prediction scoring ≥ c_min; **precision at
  c_min**: predictions scoring ≥ c_min that match a fruit.

Every figure is also given per occlusion bin (Table II's φ bins, φ of the annotation: the file's
``occlusion``, else eq. (7) from the annotated masks and the depth).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from harvest_bt.detection.inference import predict
from harvest_bt.method.candidates import build_candidates
from harvest_bt.method.occlusion import occlusion_index
from harvest_bt.method.params import PERCEPTION
from harvest_bt.method.perception import mask_median_depth
from harvest_bt.metrics import PHI_BINS, phi_bin
from harvest_bt.types import Detection, RGBDFrame

from .coco import CocoImage, CocoSet, mask_bbox
from .data import read_rgb

MATCH_IOU = 0.5


@dataclass
class FruitResult:
    """One annotated fruit after matching: φ, matched score (None: missed), pixel and 3-D errors."""

    image_id: int
    phi: float | None
    score: float | None
    px_error: float | None
    mm_error: float | None
    kept_3d: bool | None


@dataclass
class DetectorEvaluation:
    """Everything :func:`evaluate_detector` measured; :meth:`summary` is the JSON report."""

    fruits: list[FruitResult] = field(default_factory=list)
    coco_results: list[dict[str, Any]] = field(default_factory=list)
    predictions_above: int = 0
    predictions_matched_above: int = 0
    images: int = 0
    wall_s: float = 0.0
    inference_s: float = 0.0
    mask_ap: float | None = None
    mask_ap50: float | None = None
    c_min: float = PERCEPTION.c_min

    def summary(self) -> dict[str, Any]:
        out = {"images": self.images, "fruits": len(self.fruits), "mask_ap": self.mask_ap, "mask_ap50": self.mask_ap50,
               "c_min": self.c_min,
               "precision_at_c_min": (self.predictions_matched_above / self.predictions_above
                                      if self.predictions_above else None),
               "inference_ms_per_frame": 1000.0 * self.inference_s / self.images if self.images else None,
               **_fruit_figures(self.fruits, self.c_min)}
        out["phi_bins"] = []
        for i, (lo, hi) in enumerate(PHI_BINS):
            group = [f for f in self.fruits if f.phi is not None and phi_bin(f.phi) == i]
            out["phi_bins"].append({"phi": [lo, hi], **_fruit_figures(group, self.c_min)})
        heavy = [f for f in self.fruits if f.phi is not None and f.phi >= 0.5]
        out["phi_at_least_0.5"] = _fruit_figures(heavy, self.c_min)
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


def match(gt_masks: list[np.ndarray], detections: list[Detection], iou: float = MATCH_IOU) -> dict[int, int]:
    """Annotated fruit index → prediction index: predictions by falling score, each taking the
    unmatched fruit it overlaps most (IoU ≥ ``iou``)."""
    ious = _iou_matrix(gt_masks, [d.mask for d in detections])
    pairs: dict[int, int] = {}
    for j in np.argsort([-d.confidence for d in detections], kind="stable"):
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


def evaluate_detector(model, data: CocoSet, c_min: float = PERCEPTION.c_min, max_images: int | None = None,
                      progress: bool = False, keep_predictions: bool = False) -> tuple[DetectorEvaluation, list]:
    """Run ``model`` on ``data``'s images (the first ``max_images``) and measure it (module doc).
    Returns the evaluation and, with ``keep_predictions``, [(image, detections)] for the figure."""
    from tqdm import tqdm

    images = data.images[:max_images] if max_images else data.images
    ev = DetectorEvaluation(c_min=c_min)
    kept_predictions = []
    start = time.perf_counter()
    for image in tqdm(images, desc="eval-detector", unit="frame", disable=not progress, dynamic_ncols=True):
        rgb = read_rgb(image)
        t = time.perf_counter()
        detections = predict(model, rgb)
        ev.inference_s += time.perf_counter() - t
        ev.images += 1
        if keep_predictions:
            kept_predictions.append((image, detections))
        for det in detections:
            ev.coco_results.append({"image_id": image.id, "category_id": 1, "score": det.confidence,
                                    "segmentation": _rle(det.mask)})
        anns = [a for a in image.annotations if not a.extra.get("iscrowd")]
        gt_masks = [a.mask(image.height, image.width) for a in anns]
        pairs = match(gt_masks, detections)
        frame = _frame(image)
        truth_dets = gt_dets(gt_masks, anns)
        for j, det in enumerate(detections):
            if det.confidence >= c_min:
                ev.predictions_above += 1
                ev.predictions_matched_above += int(j in pairs.values())
        for i, ann in enumerate(anns):
            phi = ann.extra.get("occlusion")
            if phi is None and frame is not None:
                phi = _phi(gt_masks, i, frame.depth)
            det = detections[pairs[i]] if i in pairs else None
            px = mm = kept = None
            if det is not None and ann.keypoint is not None and ann.keypoint[2] > 0:
                px = float(np.hypot(det.u[0] - ann.keypoint[0], det.u[1] - ann.keypoint[1]))
                if frame is not None:
                    truth = _true_point(frame, ann, gt_masks[i], [d for k, d in enumerate(truth_dets) if k != i])
                    estimate = _point_3d(frame, det, [d for d in detections if d is not det])
                    kept = estimate is not None
                    if estimate is not None and truth is not None:
                        mm = 1000.0 * float(np.linalg.norm(estimate - truth))
            ev.fruits.append(FruitResult(image.id, None if phi is None else float(phi),
                                         None if det is None else det.confidence, px, mm, kept))
    ev.wall_s = time.perf_counter() - start
    ev.mask_ap, ev.mask_ap50 = _coco_ap(data, images, ev.coco_results)
    return ev, kept_predictions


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


def _rle(mask: np.ndarray) -> dict[str, Any]:
    from pycocotools import mask as mask_utils

    rle = mask_utils.encode(np.asfortranarray(mask.astype(np.uint8)))
    return {"size": list(rle["size"]), "counts": rle["counts"]}


def _coco_ap(data: CocoSet, images: list[CocoImage], results: list[dict[str, Any]]) -> tuple[float | None, float | None]:
    """(mask AP, AP50) of ``results`` on ``images`` by pycocotools' COCOeval (quietly)."""
    import contextlib
    import io

    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    gt_images, gt_anns = [], []
    for image in images:
        gt_images.append({"id": image.id, "width": image.width, "height": image.height, "file_name": image.path.name})
        for ann in image.annotations:
            mask = ann.mask(image.height, image.width)
            gt_anns.append({"id": len(gt_anns) + 1, "image_id": image.id, "category_id": 1, "segmentation": _rle(mask),
                            "area": float(mask.sum()), "bbox": mask_bbox(mask), "iscrowd": int(bool(ann.extra.get("iscrowd")))})
    if not gt_anns:
        return None, None
    with contextlib.redirect_stdout(io.StringIO()):
        gt = COCO()
        gt.dataset = {"images": gt_images, "annotations": gt_anns, "categories": [{"id": 1, "name": "fruit"}]}
        gt.createIndex()
        if not results:
            return 0.0, 0.0
        dt = gt.loadRes(results)
        ev = COCOeval(gt, dt, "segm")
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    return float(max(ev.stats[0], 0.0)), float(max(ev.stats[1], 0.0))

