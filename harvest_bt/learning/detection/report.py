"""``eval-detector``'s files: ``detector_eval.json`` (every figure), ``detector_eval.md`` (the
tables), ``predictions.png`` (the paper's Fig. 3 pair: per frame, the annotation beside the
prediction — masks or boxes, harvest points, scores), ``predictions.json`` (every prediction as COCO
results: box, score, harvest point, mask as RLE) and ``overlays/`` (one image per frame: labels and
predictions on one picture, coloured by what the matching made of them, for a person to look at)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from harvest_bt.outputs import write_atomic
from harvest_bt.types import Detection

from .coco import CocoImage
from .data import read_rgb
from .fitting import detection_box
from .labelled import size_label
from .metrics import FrameVerdict

#: a distinct colour per instance (BGR), cycled
_COLOURS = [(255, 200, 0), (0, 220, 255), (255, 0, 200), (0, 255, 120), (60, 120, 255), (200, 255, 60)]


def _fmt(value: Any, scale: float = 1.0, digits: int = 2) -> str:
    return "–" if value is None else f"{value * scale:.{digits}f}"


def _pct(value: Any) -> str:
    return "–" if value is None else f"{100 * value:.1f} %"


def markdown(summary: dict[str, Any], title: str) -> str:
    """The figures as Markdown tables: overall, by size in the camera frame, by occlusion bin."""
    s = summary
    fit = s.get("fit") or {}
    ignored = ", ".join(f"{n} {why}" for why, n in (s.get("ignored") or {}).items()) or "none"
    lines = [f"# {title}", "",
             f"{s['images']} frames, {s['fruits']} counted fruits (ignored: {ignored}); c_min = {s['c_min']}; "
             f"fit: {fit.get('mode', 'none')} into {'×'.join(str(v) for v in fit.get('frame', [])) or 'the frame'}; "
             f"inference {_fmt(s['inference_ms_per_frame'], digits=0)} ms/frame on this machine.", "",
             "| box AP | box AP50 | mask AP | mask AP50 | recall@c_min | precision@c_min | HP error px (median / p90) | HP error mm (median / p90) | kept by eq. (5) |",
             "|---|---|---|---|---|---|---|---|---|",
             f"| {_fmt(s.get('box_ap'), digits=3)} | {_fmt(s.get('box_ap50'), digits=3)} | "
             f"{_fmt(s['mask_ap'], digits=3)} | {_fmt(s['mask_ap50'], digits=3)} | {_pct(s['recall_at_c_min'])} | "
             f"{_pct(s['precision_at_c_min'])} | {_fmt(s['hp_error_px_median'])} / {_fmt(s['hp_error_px_p90'])} | "
             f"{_fmt(s['hp_error_mm_median'])} / {_fmt(s['hp_error_mm_p90'])} | {_pct(s['kept_by_eq5'])} |", ""]
    if s.get("size_bins"):
        lines += ["| size (px, √area in the frame) | fruits | box AP50 | recall@c_min | predictions@c_min | precision@c_min |",
                  "|---|---|---|---|---|---|"]
        for i, b in enumerate(s["size_bins"]):
            lines.append(f"| {size_label(i)} | {b['n']} | {_fmt(b['box_ap50'], digits=3)} | {_pct(b['recall_at_c_min'])} | "
                         f"{b['predictions_at_c_min']} | {_pct(b['precision_at_c_min'])} |")
        lines.append("")
    if any(b["n"] for b in s["phi_bins"]):
        lines += ["| φ | fruits | recall@c_min | HP error px (median) | HP error mm (median) |", "|---|---|---|---|---|"]
        rows = [(f"[{lo:.2f}, {hi:.2f}{']' if hi == 1.0 else ')'}", b) for b in s["phi_bins"] for lo, hi in [b["phi"]]]
        rows.append(("≥ 0.5", s["phi_at_least_0.5"]))
        for label, b in rows:
            lines.append(f"| {label} | {b['n']} | {_pct(b['recall_at_c_min'])} | {_fmt(b['hp_error_px_median'])} | "
                         f"{_fmt(b['hp_error_mm_median'])} |")
    return "\n".join(lines).rstrip("\n") + "\n"


def write_report(out_dir: Path, summary: dict[str, Any], title: str,
                 predictions: list[tuple[CocoImage, list[Detection]]], figure_frames: int = 8,
                 c_min: float = 0.5, results: list[dict[str, Any]] | None = None) -> list[Path]:
    """Write the tables, the figure and (given ``results``) ``predictions.json`` into ``out_dir``
    (created); returns their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / "detector_eval.json", out_dir / "detector_eval.md"]
    write_atomic(paths[0], json.dumps(summary, indent=2))
    write_atomic(paths[1], markdown(summary, title))
    if results is not None:
        paths.append(out_dir / "predictions.json")
        write_atomic(paths[-1], json.dumps(results))
    if predictions and figure_frames > 0:
        paths.append(out_dir / "predictions.png")
        figure(predictions, paths[-1], figure_frames, c_min)
    return paths


def figure_picks(n_frames: int, frames: int) -> set[int]:
    """The frame indices ``predictions.png`` shows: ``frames`` spread over the set."""
    if n_frames <= 0 or frames <= 0:
        return set()
    return {int(k) for k in np.unique(np.linspace(0, n_frames - 1, min(frames, n_frames)).astype(int))}


def figure(predictions: list[tuple[CocoImage, list[Detection]]], path: Path, frames: int, c_min: float) -> None:
    """Rows of (annotation | prediction) pairs for ``frames`` frames spread over the set."""
    import cv2

    rows = []
    for k in sorted(figure_picks(len(predictions), frames)):
        image, detections = predictions[k]
        rgb = read_rgb(image)
        left, right = rgb[..., ::-1].copy(), rgb[..., ::-1].copy()
        for i, ann in enumerate(image.annotations):
            colour = _COLOURS[i % len(_COLOURS)]
            point = ann.keypoint[:2] if ann.keypoint and ann.keypoint[2] else None
            if ann.has_mask:
                _draw(left, ann.mask(image.height, image.width), point, colour, None)
            else:
                _draw_box(left, _xyxy(ann.box(image.height, image.width)), colour, None, point)
        for i, det in enumerate(d for d in detections if d.confidence >= c_min):
            _draw(right, det.mask, det.u, _COLOURS[i % len(_COLOURS)], det.confidence)
        cv2.putText(left, "annotation", (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 2)
        cv2.putText(right, f"prediction (c >= {c_min})", (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 2)
        pair = np.hstack([left, np.full((left.shape[0], 6, 3), 255, np.uint8), right])
        rows.append(cv2.resize(pair, (pair.shape[1] // 2, pair.shape[0] // 2), interpolation=cv2.INTER_AREA))
    width = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 6), (0, width - r.shape[1]), (0, 0)), constant_values=255) for r in rows]
    cv2.imwrite(str(path), np.vstack(rows))


#: overlay colours (BGR): a labelled fruit found, missed, ignored; a prediction that is wrong
FOUND, MISSED, IGNORED, FALSE = (60, 220, 60), (0, 200, 255), (170, 170, 170), (40, 40, 255)


class OverlayWriter:
    """``on_frame`` for :func:`~.metrics.evaluate_detector`: writes ``overlays/<frame>.jpg`` per
    frame — labelled fruits as boxes (green: found, amber: missed, grey: ignored), predictions at or
    above c_min as their mask outline and box with the score (green: matched, red: no fruit there,
    grey: on an ignored fruit) and harvest points as dots; a legend line with the frame's counts."""

    def __init__(self, out_dir: Path, c_min: float, limit: int | None = None) -> None:
        self.dir, self.c_min, self.limit, self.written = out_dir / "overlays", c_min, limit, 0
        self.dir.mkdir(parents=True, exist_ok=True)

    def __call__(self, image: CocoImage, rgb: np.ndarray, detections: list[Detection], verdict: FrameVerdict) -> None:
        import cv2

        if self.limit is not None and self.written >= self.limit:
            return
        canvas = rgb[..., ::-1].copy()
        for k, ann in enumerate(image.annotations):
            state = verdict.fruits[k]
            colour = IGNORED if isinstance(state, str) else MISSED if state is None else FOUND
            if state is not None and not isinstance(state, str) and detections[state].confidence < self.c_min:
                colour = MISSED  # matched only below c_min: missed at c_min
            point = ann.keypoint[:2] if ann.keypoint and ann.keypoint[2] else None
            _draw_box(canvas, _xyxy(ann.box(image.height, image.width)), colour, None, point, thickness=2)
        counts = {"match": 0, "false": 0, "ignored": 0}
        for det, state in zip(detections, verdict.predictions):
            if det.confidence < self.c_min:
                continue
            counts[state] += 1
            colour = FOUND if state == "match" else FALSE if state == "false" else IGNORED
            contours, _ = cv2.findContours(det.mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            cv2.drawContours(canvas, contours, -1, colour, 1)
            _draw_box(canvas, detection_box(det), colour, det.confidence, det.u, thickness=1)
        missed = sum(1 for k, st in enumerate(verdict.fruits) if st is None or (
            not isinstance(st, str) and detections[st].confidence < self.c_min))
        legend = (f"c>={self.c_min}: {counts['match']} right, {counts['false']} wrong, {missed} missed, "
                  f"{sum(isinstance(st, str) for st in verdict.fruits)} ignored (box: label, outline: prediction)")
        cv2.rectangle(canvas, (0, 0), (canvas.shape[1], 20), (0, 0, 0), -1)
        cv2.putText(canvas, legend, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1)
        cv2.imwrite(str(self.dir / f"{image.path.stem}.jpg"), canvas, [cv2.IMWRITE_JPEG_QUALITY, 88])
        self.written += 1


def _xyxy(box_xywh: list[float]) -> np.ndarray:
    x, y, w, h = box_xywh
    return np.array([x, y, x + w, y + h], float)


def _draw_box(canvas: np.ndarray, box: np.ndarray, colour, score: float | None, point, thickness: int = 2) -> None:
    import cv2

    x0, y0, x1, y1 = (int(round(float(v))) for v in box)
    cv2.rectangle(canvas, (x0, y0), (max(x0, x1 - 1), max(y0, y1 - 1)), colour, thickness)
    if point is not None:
        cv2.circle(canvas, (int(round(float(point[0]))), int(round(float(point[1])))), 3, colour, -1)
    if score is not None:
        cv2.putText(canvas, f"{score:.2f}", (x0, max(30, y0 - 3)), cv2.FONT_HERSHEY_SIMPLEX, 0.4, colour, 1)


def _draw(canvas: np.ndarray, mask: np.ndarray, point, colour, score: float | None) -> None:
    import cv2

    tint = canvas[mask].astype(np.float32) * 0.55 + np.array(colour, np.float32) * 0.45
    canvas[mask] = tint.astype(np.uint8)
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    cv2.drawContours(canvas, contours, -1, colour, 2)
    if point is not None:
        u, v = int(round(float(point[0]))), int(round(float(point[1])))
        cv2.circle(canvas, (u, v), 6, (0, 0, 0), -1)
        cv2.circle(canvas, (u, v), 4, (0, 0, 255), -1)
    if score is not None and contours:
        x, y, _, _ = cv2.boundingRect(max(contours, key=cv2.contourArea))
        cv2.putText(canvas, f"{score:.2f}", (x, max(14, y - 4)), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 2)
