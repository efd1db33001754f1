"""``eval-detector``'s files: ``detector_eval.json`` (every figure), ``detector_eval.md`` (the
tables) and ``predictions.png`` (the paper's Fig. 3 pair: per frame, the annotation beside the
prediction — masks, harvest points, scores)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from harvest_bt.types import Detection

from .coco import CocoImage
from .data import read_rgb

#: a distinct colour per instance (BGR), cycled
_COLOURS = [(255, 200, 0), (0, 220, 255), (255, 0, 200), (0, 255, 120), (60, 120, 255), (200, 255, 60)]


def _fmt(value: Any, scale: float = 1.0, digits: int = 2) -> str:
    return "–" if value is None else f"{value * scale:.{digits}f}"


def _pct(value: Any) -> str:
    return "–" if value is None else f"{100 * value:.1f} %"


def markdown(summary: dict[str, Any], title: str) -> str:
    """The figures as two Markdown tables: overall, and by occlusion bin."""
    s = summary
    lines = [f"# {title}", "",
             f"{s['images']} frames, {s['fruits']} annotated fruits; c_min = {s['c_min']}; "
             f"inference {_fmt(s['inference_ms_per_frame'], digits=0)} ms/frame on this machine.", "",
             "| mask AP | mask AP50 | recall@c_min | precision@c_min | HP error px (median / p90) | HP error mm (median / p90) | kept by eq. (5) |",
             "|---|---|---|---|---|---|---|",
             f"| {_fmt(s['mask_ap'], digits=3)} | {_fmt(s['mask_ap50'], digits=3)} | {_pct(s['recall_at_c_min'])} | "
             f"{_pct(s['precision_at_c_min'])} | {_fmt(s['hp_error_px_median'])} / {_fmt(s['hp_error_px_p90'])} | "
             f"{_fmt(s['hp_error_mm_median'])} / {_fmt(s['hp_error_mm_p90'])} | {_pct(s['kept_by_eq5'])} |", "",
             "| φ | fruits | recall@c_min | HP error px (median) | HP error mm (median) |", "|---|---|---|---|---|"]
    rows = [(f"[{lo:.2f}, {hi:.2f}{']' if hi == 1.0 else ')'}", b) for b in s["phi_bins"] for lo, hi in [b["phi"]]]
    rows.append(("≥ 0.5", s["phi_at_least_0.5"]))
    for label, b in rows:
        lines.append(f"| {label} | {b['n']} | {_pct(b['recall_at_c_min'])} | {_fmt(b['hp_error_px_median'])} | "
                     f"{_fmt(b['hp_error_mm_median'])} |")
    return "\n".join(lines) + "\n"


def write_report(out_dir: Path, summary: dict[str, Any], title: str,
                 predictions: list[tuple[CocoImage, list[Detection]]], figure_frames: int = 8,
                 c_min: float = 0.5) -> list[Path]:
    """Write the three files into ``out_dir`` (created); returns their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / "detector_eval.json", out_dir / "detector_eval.md"]
    paths[0].write_text(json.dumps(summary, indent=2))
    paths[1].write_text(markdown(summary, title))
    if predictions and figure_frames > 0:
        paths.append(out_dir / "predictions.png")
        figure(predictions, paths[-1], figure_frames, c_min)
    return paths


def figure(predictions: list[tuple[CocoImage, list[Detection]]], path: Path, frames: int, c_min: float) -> None:
    """Rows of (annotation | prediction) pairs for ``frames`` frames spread over the set."""
    import cv2

    picks = np.unique(np.linspace(0, len(predictions) - 1, min(frames, len(predictions))).astype(int))
    rows = []
    for k in picks:
        image, detections = predictions[int(k)]
        rgb = read_rgb(image)
        left, right = rgb[..., ::-1].copy(), rgb[..., ::-1].copy()
        for i, ann in enumerate(image.annotations):
            _draw(left, ann.mask(image.height, image.width), ann.keypoint[:2] if ann.keypoint and ann.keypoint[2] else None,
                  _COLOURS[i % len(_COLOURS)], None)
        for i, det in enumerate(d for d in detections if d.confidence >= c_min):
            _draw(right, det.mask, det.u, _COLOURS[i % len(_COLOURS)], det.confidence)
        cv2.putText(left, "annotation", (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 2)
        cv2.putText(right, f"prediction (c >= {c_min})", (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 2)
        pair = np.hstack([left, np.full((left.shape[0], 6, 3), 255, np.uint8), right])
        rows.append(cv2.resize(pair, (pair.shape[1] // 2, pair.shape[0] // 2), interpolation=cv2.INTER_AREA))
    width = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 6), (0, width - r.shape[1]), (0, 0)), constant_values=255) for r in rows]
    cv2.imwrite(str(path), np.vstack(rows))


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
