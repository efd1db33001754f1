"""Eq. (10) and Algorithm 1's persistence steps: match/blend, hold with decay, abort after T_max."""

import numpy as np
import pytest

from harvest_bt.method.persistence import (
    associate,
    hold,
    mask_iou,
    should_abort,
    start_target,
    track_step,
    update_on_match,
)
from harvest_bt.types import Candidate, Detection, TargetEstimate

SHAPE = (40, 40)


def box(rows, cols):
    m = np.zeros(SHAPE, dtype=bool)
    m[rows[0] : rows[1], cols[0] : cols[1]] = True
    return m


def cand(mask, P_B, c=0.9, source_id=None):
    det = Detection(mask=mask, u=np.zeros(2), confidence=c, source_id=source_id)
    return Candidate(detection=det, u_star=np.zeros(2, int), z_med=1.0, P_C=np.zeros(3), P_B=np.array(P_B))


TARGET_MASK = box((10, 20), (10, 20))
P0 = np.array([0.5, 0.0, 0.3])


def target(confidence=0.9, n_lost=0):
    return TargetEstimate(P_hat=P0.copy(), mask=TARGET_MASK, valid=True, confidence=confidence, n_lost=n_lost)


def test_mask_iou():
    a = box((0, 2), (0, 2))
    b = box((0, 2), (1, 3))  # 2 shared of 6 in the union
    assert mask_iou(a, b) == pytest.approx(1 / 3)
    assert mask_iou(a, a) == 1.0
    assert mask_iou(np.zeros(SHAPE, bool), np.zeros(SHAPE, bool)) == 0.0


def test_overlapping_neighbour_5cm_away_is_not_matched():
    neighbour = cand(box((10, 20), (12, 22)), P0 + [0.05, 0.0, 0.0])  # IoU 80/120, 5 cm off
    assert associate([neighbour], P0, TARGET_MASK) is None
    est, j, abort = track_step(target(), [neighbour])
    assert j is None and not est.valid and not abort


def test_close_detection_without_overlap_is_not_matched():
    elsewhere = cand(box((25, 35), (25, 35)), P0 + [0.01, 0.0, 0.0])
    assert associate([elsewhere], P0, TARGET_MASK) is None


def test_thresholds_are_strict():
    line = box((0, 1), (0, 10))
    three = box((0, 1), (0, 3))  # IoU = 3/10 exactly
    assert associate([cand(three, [0.0, 0.0, 0.0])], np.zeros(3), line, tau_iou=0.3) is None
    assert associate([cand(three, [0.0, 0.0, 0.0])], np.zeros(3), line, tau_iou=0.29) == 0
    at_tau_p = cand(line, [0.03, 0.0, 0.0])  # exactly tau_p away
    assert associate([at_tau_p], np.zeros(3), line, tau_p=0.03) is None


def test_best_match_by_iou_then_distance_then_index():
    full = cand(TARGET_MASK, P0 + [0.02, 0.0, 0.0])  # IoU 1, 2 cm
    shifted = cand(box((10, 20), (11, 21)), P0)  # IoU 90/110, 0 cm
    assert associate([shifted, full], P0, TARGET_MASK) == 1
    near = cand(TARGET_MASK, P0 + [0.005, 0.0, 0.0])
    assert associate([full, near], P0, TARGET_MASK) == 1
    assert associate([near, near], P0, TARGET_MASK) == 0


def test_start_target_from_candidate():
    c = cand(TARGET_MASK, [0.4, 0.1, 0.2], c=0.8, source_id=7)
    est = start_target(c)
    np.testing.assert_allclose(est.P_hat, [0.4, 0.1, 0.2])
    assert est.mask is TARGET_MASK and est.valid and est.confidence == 0.8
    assert est.n_lost == 0 and est.source_id == 7


def test_matching_detection_is_blended_with_alpha():
    est = target(confidence=0.4, n_lost=2)
    est.valid = False
    new_mask = box((10, 20), (11, 21))
    match = cand(new_mask, [0.51, 0.01, 0.3], c=0.7)
    out = update_on_match(est, match, alpha=0.5)
    np.testing.assert_allclose(out.P_hat, [0.505, 0.005, 0.3])
    assert out.valid and out.confidence == 0.7 and out.n_lost == 0 and out.mask is new_mask
    np.testing.assert_allclose(update_on_match(est, match, alpha=0.25).P_hat, [0.5025, 0.0025, 0.3])
    # The input estimate is untouched.
    np.testing.assert_allclose(est.P_hat, P0)
    assert not est.valid and est.n_lost == 2 and est.mask is TARGET_MASK


def test_track_step_matches_and_resets():
    est = target(confidence=0.3, n_lost=4)
    match = cand(TARGET_MASK, P0 + [0.01, 0.0, 0.0], c=0.95)
    out, j, abort = track_step(est, [cand(box((30, 40), (30, 40)), P0), match], alpha=0.5)
    assert j == 1 and not abort
    np.testing.assert_allclose(out.P_hat, P0 + [0.005, 0.0, 0.0])
    assert out.valid and out.confidence == 0.95 and out.n_lost == 0


def test_hold_decays_confidence_over_three_misses():
    est = target(confidence=0.9)
    for _ in range(3):
        est = hold(est, gamma=0.8)
    assert est.confidence == pytest.approx(0.9 * 0.8**3)
    assert est.n_lost == 3 and not est.valid
    np.testing.assert_allclose(est.P_hat, P0)
    assert est.mask is TARGET_MASK


def test_should_abort_after_more_than_t_max():
    assert not should_abort(5, T_max=5)
    assert should_abort(6, T_max=5)
    assert not should_abort(0, T_max=0)
    assert should_abort(1, T_max=0)


def test_track_step_aborts_on_miss_t_max_plus_one():
    est = target()
    flags = []
    for _ in range(6):
        est, j, abort = track_step(est, [], T_max=5)
        assert j is None
        flags.append(abort)
    assert flags == [False] * 5 + [True]
    assert est.n_lost == 6


def test_t_max_zero_aborts_at_first_miss():
    est, j, abort = track_step(target(), [], T_max=0)
    assert j is None and abort and est.n_lost == 1
