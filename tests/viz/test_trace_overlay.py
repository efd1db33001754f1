"""trace.npz limit checks on hand-made traces, and the query overlay."""

from __future__ import annotations

import numpy as np

from harvest_bt.trace import check_limits
from harvest_bt.types import Candidate, Detection, RGBDFrame, TargetEstimate
from harvest_bt.viz.overlay import draw_overlay


def trace(q, qd):
    q, qd = np.asarray(q, float), np.asarray(qd, float)
    return {"t": np.arange(len(q)) / 12.0, "q": q, "q_cmd": q, "qd": qd, "q_lower": np.array([-1.0, -2.0]),
            "q_upper": np.array([1.0, 2.0]), "qd_max": np.array([1.0, 0.5]), "joint_names": np.array(["a", "b"])}


def test_a_trace_within_limits_has_no_problem():
    assert check_limits(trace([[0, 0], [0.99, -1.99]], [[0.5, 0.5], [-1.0, 0.0]])) == []


def test_position_and_velocity_violations_are_named():
    problems = check_limits(trace([[0, 0], [1.2, 0]], [[0, 0], [0, -0.6]]))
    assert any(p.startswith("q[a] = 1.2000 outside [-1.0000, 1.0000] at t = 0.083 s") for p in problems)
    assert any(p.startswith("qd[b] = -0.6000 beyond ±0.5000") for p in problems)


def test_overlay_draws_detections_candidates_and_the_held_target():
    h, w = 120, 160
    rgb = np.zeros((h, w, 3), np.uint8)
    mask = np.zeros((h, w), bool)
    mask[40:80, 60:100] = True
    K = np.array([[100.0, 0, 80], [0, 100.0, 60], [0, 0, 1]])
    frame = RGBDFrame(rgb=rgb, depth=np.ones((h, w), np.float32), K=K, T_BC=np.eye(4))
    det = Detection(mask=mask, u=np.array([80.0, 60.0]), confidence=0.9, source_id=1)
    cand = Candidate(det, u_star=np.array([80, 60]), z_med=1.0, P_C=np.array([0, 0, 1.0]), P_B=np.array([0, 0, 1.0]),
                     phi=0.25)
    held = TargetEstimate(P_hat=np.array([0.0, 0.0, 1.0]), mask=mask, valid=False, confidence=0.58, n_lost=2, source_id=1)
    image = draw_overlay(frame, [det], [cand], held, caption="query 1")
    assert image.shape == rgb.shape and image.dtype == np.uint8
    assert image.any() and not rgb.any()  # drawn on a copy
    assert tuple(image[60, 80]) != (0, 0, 0)  # the projected P̂ marker at the image centre
