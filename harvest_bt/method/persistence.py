"""Target persistence, paper §III-F and Algorithm 1's inner loop: association (eq. 10, eq:assoc),
step 1 match-and-blend, step 2 hold with confidence decay, step 3 abort after T_max misses.

Estimates are immutable in use: every step returns a new :class:`TargetEstimate`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from harvest_bt.method.params import PERSISTENCE
from harvest_bt.types import Candidate, TargetEstimate


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks; 0.0 when both are empty."""
    a = np.asarray(a, dtype=bool)
    b = np.asarray(b, dtype=bool)
    union = np.count_nonzero(a | b)
    if union == 0:
        return 0.0
    return np.count_nonzero(a & b) / union


def associate(
    candidates: Sequence[Candidate],
    P_hat: np.ndarray,
    M_hat: np.ndarray,
    tau_iou: float = PERSISTENCE.tau_iou,
    tau_p: float = PERSISTENCE.tau_p,
) -> int | None:
    """Eq. (10): index j of the candidate with IoU(M_j, M̂) > τ_iou and ‖P_j^B − P̂‖ < τ_p (strict,
    as in the paper), or None. Among several, the largest IoU wins, then the smaller distance, then the
    lower index.
    """
    P_hat = np.asarray(P_hat, dtype=float)
    best: tuple[float, float, int] | None = None
    for j, c in enumerate(candidates):
        dist = float(np.linalg.norm(np.asarray(c.P_B, dtype=float) - P_hat))
        if not dist < tau_p:
            continue  # the cheap test first: no IoU over the frame for far candidates
        iou = mask_iou(c.mask, M_hat)
        if not iou > tau_iou:
            continue
        key = (-iou, dist, j)
        if best is None or key < best:
            best = key
    return None if best is None else best[2]


def start_target(candidate: Candidate) -> TargetEstimate:
    """Algorithm 1, line 6: P̂ ← P_i*^B, M̂ ← M_i*, n_lost ← 0; it starts valid with ĉ = c_i*."""
    return TargetEstimate(
        P_hat=np.array(candidate.P_B, dtype=float),
        mask=candidate.mask,
        valid=True,
        confidence=float(candidate.confidence),
        n_lost=0,
        source_id=candidate.source_id,
        mask_T_BC=candidate.T_BC,
    )


def update_on_match(est: TargetEstimate, candidate: Candidate, alpha: float = PERSISTENCE.alpha) -> TargetEstimate:
    """Step 1: P̂ ← (1 − α)P̂ + α P_j^B, v ← 1, ĉ ← c_j, M̂ ← M_j, n_lost ← 0.

    ``source_id`` stays the one of the selected target (set by :func:`start_target`): it names the
    fruit being harvested, even if a matched detection carries another ground-truth id.
    """
    P_j = np.asarray(candidate.P_B, dtype=float)
    return TargetEstimate(
        P_hat=(1.0 - alpha) * np.asarray(est.P_hat, dtype=float) + alpha * P_j,
        mask=candidate.mask,
        valid=True,
        confidence=float(candidate.confidence),
        n_lost=0,
        source_id=est.source_id,
        mask_T_BC=candidate.T_BC,
    )


def hold(est: TargetEstimate, gamma: float = PERSISTENCE.gamma) -> TargetEstimate:
    """Step 2: keep P̂ and M̂, v ← 0, ĉ ← γ ĉ, n_lost ← n_lost + 1."""
    return TargetEstimate(
        P_hat=np.array(est.P_hat, dtype=float),
        mask=est.mask,
        valid=False,
        confidence=gamma * est.confidence,
        n_lost=est.n_lost + 1,
        source_id=est.source_id,
        mask_T_BC=est.mask_T_BC,
    )


def should_abort(n_lost: int, T_max: int = PERSISTENCE.T_max) -> bool:
    """Step 3: abort (retract, reschedule) once the miss has lasted more than T_max cycles."""
    return n_lost > T_max


def track_step(
    est: TargetEstimate,
    candidates: Sequence[Candidate],
    alpha: float = PERSISTENCE.alpha,
    gamma: float = PERSISTENCE.gamma,
    tau_iou: float = PERSISTENCE.tau_iou,
    tau_p: float = PERSISTENCE.tau_p,
    T_max: int = PERSISTENCE.T_max,
    reference_mask: np.ndarray | None = None,
) -> tuple[TargetEstimate, int | None, bool]:
    """One cycle of Algorithm 1's inner loop: match-and-update (step 1) or hold (step 2), then the
    abort test (step 3). Returns (new estimate, matched candidate index or None, abort flag).

    ``reference_mask`` is the mask eq. (10) compares against, default M̂ itself; the caller may pass
    M̂ carried into the current view (:func:`harvest_bt.method.mask_transfer.transfer_mask`).
    """
    j = associate(candidates, est.P_hat, est.mask if reference_mask is None else reference_mask, tau_iou, tau_p)
    if j is not None:
        return update_on_match(est, candidates[j], alpha), j, False
    held = hold(est, gamma)
    return held, None, should_abort(held.n_lost, T_max)
