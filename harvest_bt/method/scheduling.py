"""Task-level scheduling, eq. (8) (eq:score, paper §III-C): J(i) = w_o(1 − φ_i) − w_d·d̂_i and the
selection i* = argmax J, recomputed from scratch after every pick; and the reach test that keeps a
candidate the arm cannot get to (a false detection beyond the canopy) out of the ranking.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from harvest_bt.method.approach import approach_axis, grasp_orientation
from harvest_bt.method.params import SCHEDULING
from harvest_bt.types import Candidate


def pregrasp_position(P: np.ndarray, standoff: float = SCHEDULING.standoff) -> np.ndarray:
    """The pre-grasp position of eq. (8)'s d̂: P moved back by ``standoff`` m toward the base z-axis.

    The paper does not define the pre-grasp pose; our convention is a horizontal, radial approach from
    the base (:func:`~harvest_bt.method.approach.approach_axis`): pre-grasp = P − standoff·axis(P).
    """
    P = np.asarray(P, dtype=float)
    return P - standoff * approach_axis(P)


def approach_poses(P: np.ndarray, standoff: float = SCHEDULING.standoff) -> tuple[np.ndarray, np.ndarray]:
    """The two TCP poses (4×4, base frame) an attempt at ``P`` passes through: the pre-grasp of
    :func:`pregrasp_position` and the grasp at P, both in the approach convention's orientation."""
    P = np.asarray(P, dtype=float)
    pregrasp, grasp = np.eye(4), np.eye(4)
    pregrasp[:3, :3] = grasp[:3, :3] = grasp_orientation(approach_axis(P))
    pregrasp[:3, 3], grasp[:3, 3] = pregrasp_position(P, standoff), P
    return pregrasp, grasp


def split_by_reach(candidates: list[Candidate], reachable: Callable[[np.ndarray], bool],
                   standoff: float = SCHEDULING.standoff) -> tuple[list[Candidate], list[Candidate]]:
    """(reachable, out of reach): a candidate is reachable when ``reachable`` (the motion driver's
    IK test) accepts both its :func:`approach_poses`. Order is kept."""
    kept, out = [], []
    for c in candidates:
        (kept if all(reachable(T) for T in approach_poses(c.P_B, standoff)) else out).append(c)
    return kept, out


def normalised_travel(
    p_ee: np.ndarray, P: np.ndarray, standoff: float = SCHEDULING.standoff,
    workspace_diameter: float = SCHEDULING.workspace_diameter,
) -> float:
    """d̂_i of eq. (8): straight-line ‖pre-grasp(P_i) − p_ee‖ divided by the workspace diameter."""
    gap = pregrasp_position(P, standoff) - np.asarray(p_ee, dtype=float)
    return float(np.linalg.norm(gap)) / workspace_diameter


def priority(phi: float, d_hat: float, w_o: float = SCHEDULING.w_o, w_d: float = SCHEDULING.w_d) -> float:
    """Eq. (8): J = w_o (1 − φ) − w_d d̂ (least occluded first, then nearest)."""
    return w_o * (1.0 - phi) - w_d * d_hat


def rank_candidates(
    candidates: list[Candidate],
    p_ee: np.ndarray,
    w_o: float = SCHEDULING.w_o,
    w_d: float = SCHEDULING.w_d,
    standoff: float = SCHEDULING.standoff,
    workspace_diameter: float = SCHEDULING.workspace_diameter,
) -> list[Candidate]:
    """Eq. (8) over the candidate set: fill each candidate's ``priority`` with J(i) (in place) and return
    them sorted by descending J; the first is i*. The sort is stable, so ties keep the input order.
    """
    for c in candidates:
        d_hat = normalised_travel(p_ee, c.P_B, standoff, workspace_diameter)
        c.priority = priority(c.phi, d_hat, w_o, w_d)
    return sorted(candidates, key=lambda c: -c.priority)
