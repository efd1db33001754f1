"""PNG overlays of what perception and tracking saw in a frame (at a policy query, a scan, or every
frame of a look-only tree).

Every detection's mask outline and harvest point (u_i, eq. 4), the corrected pixel u* of each
candidate (eq. 5) with its φ (eq. 7) and, once ranked, its priority J (eq. 8), the selected
target's held mask M̂ and P̂ projected into the
frame, and the persistence state: green when the estimate was refreshed this cycle (v = 1),
orange with the miss count and decayed confidence while it is held (v = 0).
"""

from __future__ import annotations

import cv2
import numpy as np

from harvest_bt.types import Candidate, Detection, RGBDFrame, TargetEstimate

DETECTION, CANDIDATE, FRESH, HELD = (200, 200, 200), (0, 200, 255), (40, 220, 40), (255, 140, 0)


def _project(P_B: np.ndarray, frame: RGBDFrame) -> tuple[int, int] | None:
    if frame.T_BC is None:
        return None
    P_C = np.linalg.inv(frame.T_BC) @ np.append(P_B, 1.0)
    if P_C[2] <= 1e-6:
        return None
    uv = frame.K @ (P_C[:3] / P_C[2])
    return int(round(uv[0])), int(round(uv[1]))


def _outline(image: np.ndarray, mask: np.ndarray, colour: tuple[int, int, int], thickness: int) -> None:
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    cv2.drawContours(image, contours, -1, colour, thickness)


def draw_overlay(frame: RGBDFrame, detections: list[Detection], candidates: list[Candidate],
                 target: TargetEstimate | None, caption: str = "") -> np.ndarray:
    """The frame's RGB with detections, candidates and the target state drawn on it (RGB uint8)."""
    image = np.ascontiguousarray(frame.rgb.copy())
    scale = max(1, image.shape[1] // 320)
    for det in detections:
        _outline(image, det.mask, DETECTION, 1)
        cv2.drawMarker(image, (int(det.u[0]), int(det.u[1])), DETECTION, cv2.MARKER_CROSS, 6 * scale, 1)
    for cand in candidates:
        u = (int(cand.u_star[0]), int(cand.u_star[1]))
        cv2.circle(image, u, 3 * scale, CANDIDATE, -1)
        label = f"{cand.phi:.2f}" if cand.priority is None else f"{cand.phi:.2f} J{cand.priority:+.2f}"
        cv2.putText(image, label, (u[0] + 4 * scale, u[1] - 4 * scale), cv2.FONT_HERSHEY_SIMPLEX,
                    0.3 * scale, CANDIDATE, 1, cv2.LINE_AA)
    lines = [caption] if caption else []
    if target is not None:
        colour = FRESH if target.valid else HELD
        if target.mask is not None and target.valid:
            _outline(image, target.mask, colour, 2)
        px = _project(np.asarray(target.P_hat, float), frame)
        if px is not None:
            cv2.drawMarker(image, px, colour, cv2.MARKER_TILTED_CROSS, 14 * scale, 2)
        state = "matched" if target.valid else f"HELD: {target.n_lost} misses"
        lines.append(f"target {target.source_id if target.source_id is not None else '?'}: {state}, "
                     f"c={target.confidence:.2f}")
    for i, text in enumerate(lines):
        cv2.putText(image, text, (6, 14 * scale * (i + 1)), cv2.FONT_HERSHEY_SIMPLEX, 0.4 * scale,
                    (255, 255, 255), 1, cv2.LINE_AA)
    return image


def save_png(path, image: np.ndarray) -> None:
    """Write an RGB image as PNG (OSError when it cannot be written: OpenCV only returns False)."""
    ok, encoded = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    if not ok:
        raise OSError(f"cannot encode {path} as PNG")
    with open(path, "wb") as handle:
        handle.write(encoded.tobytes())
