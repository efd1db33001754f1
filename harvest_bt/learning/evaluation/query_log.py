"""Every policy query beside the scripted demonstrator's plan from the same state (``eval --queries``).

A learned policy fails where its chunk departs from what it imitates; the success rate does not say
where. :class:`ComparedPolicy` passes each query on to the policy, asks the scripted demonstrator
for its chunk from the same (RGB, x_t, e_t), and keeps one record per query (:func:`query_record`):
the hand's offset from P̂ and the two chunks' motions over the k actions the tree executes, in the
approach frame at P̂ (along the approach axis, sideways ``z × axis``, up). The records of an
attempt are written with that attempt's ids (``queries.jsonl`` of the evaluation's method folder).

:func:`lateral_gain` sums them up as the least-squares slope of the sideways motion of a chunk
against the sideways offset it starts from, over the queries made close in front of the fruit: 1
brings the hand back onto the approach line within a chunk, 0 ignores the offset (a per-step
hp-act shipped before: 0.14, the demonstrator 0.93, when the fruit it knocked off had been
approached 1–2 cm off the line; the run of the chunk-frame checkpoint shipped now: 0.73–0.78 at 2,000–3,000 steps).

:func:`turn_taken` does the same for the hand's orientation: the share of the turn left to the
grasp orientation that a chunk takes (the per-step checkpoints took none of it, keeping the hand at
the home orientation whatever the fruit's bearing; the chunk-frame run 0.88 at 3,000 steps).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from harvest_bt.method.approach import approach_frame, grasp_orientation
from harvest_bt.method.transforms import rotvec_to_matrix

#: queries whose hand is this far in front of P̂ along the approach axis (m) enter the lateral gain
NEAR_FRUIT = (0.0, 0.08)


def _executed(chunk: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, int | None]:
    """Summed displacement, composed rotation and first closing step of the first ``k`` actions."""
    head = chunk[:k]
    R = np.eye(3)
    for a in head:
        R = rotvec_to_matrix(a[3:6]) @ R
    closing = np.flatnonzero(head[:, 6] < 0.5)
    return head[:, :3].sum(axis=0), R, int(closing[0]) if closing.size else None


def _angle_deg(R: np.ndarray, R_other: np.ndarray) -> float:
    cos = np.clip((np.trace(R @ R_other.T) - 1.0) / 2.0, -1.0, 1.0)
    return round(float(np.degrees(np.arccos(cos))), 2)


def query_record(e_t: np.ndarray, x_t: np.ndarray, chunk: np.ndarray, reference: np.ndarray,
                 executed: int) -> dict[str, Any]:
    """One query: ``offset`` = P̂ − p (what is left to close), ``policy``/``reference`` = the motion of
    each chunk's first ``executed`` actions, all (along, side, up) in m; ``policy_close``/
    ``reference_close`` = the step each starts closing the gripper at (None: not within them);
    ``rotation_deg`` = the angle between the two chunks' rotations over those actions;
    ``turn_left_deg`` = the hand's angle from the grasp orientation at P̂ (tool z on the approach
    axis, fingers horizontal) at the query, ``policy_turn_left_deg``/``reference_turn_left_deg`` the
    angle left after each chunk's actions (a chunk that turns the hand too little leaves it)."""
    e_t = np.asarray(e_t, dtype=float)
    F = approach_frame(e_t[3:6])
    R_goal = grasp_orientation(F[0])
    R_hand = rotvec_to_matrix(np.asarray(x_t, dtype=float)[3:6])
    moved, R, close = _executed(np.asarray(chunk, dtype=float), executed)
    ref_moved, ref_R, ref_close = _executed(np.asarray(reference, dtype=float), executed)
    return {"offset": [round(float(v), 5) for v in F @ e_t[:3]], "policy": [round(float(v), 5) for v in F @ moved],
            "reference": [round(float(v), 5) for v in F @ ref_moved], "policy_close": close,
            "reference_close": ref_close, "rotation_deg": _angle_deg(R, ref_R),
            "turn_left_deg": _angle_deg(R_hand, R_goal), "policy_turn_left_deg": _angle_deg(R @ R_hand, R_goal),
            "reference_turn_left_deg": _angle_deg(ref_R @ R_hand, R_goal)}


def lateral_gain(records: list[dict[str, Any]], near: tuple[float, float] = NEAR_FRUIT) -> dict[str, Any] | None:
    """The slope of sideways motion on sideways offset, policy and reference, over the queries whose
    hand is ``near`` (m, along the axis) in front of P̂; None with fewer than 3 such queries or no
    spread in their offsets."""
    rows = [r for r in records if near[0] < r["offset"][0] < near[1]]
    if len(rows) < 3:
        return None
    x = np.array([r["offset"][1] for r in rows])
    if np.ptp(x) <= 1e-9:
        return None
    slope = lambda key: float(np.polyfit(x, [r[key][1] for r in rows], 1)[0])  # noqa: E731
    return {"queries": len(rows), "policy": round(slope("policy"), 3), "reference": round(slope("reference"), 3),
            "near_m": list(near)}


def turn_taken(records: list[dict[str, Any]], min_turn_deg: float = 5.0) -> dict[str, Any] | None:
    """The mean share of the turn left to the grasp orientation that a chunk takes, policy and
    reference, over the queries whose hand was at least ``min_turn_deg`` off it (1: the chunk turns
    the hand onto the grasp orientation, 0: it does not turn it, < 0: away); None without such a
    query or when the records have no turn fields."""
    rows = [r for r in records if r.get("turn_left_deg") is not None and r["turn_left_deg"] >= min_turn_deg]
    if not rows:
        return None
    share = lambda key: float(np.mean([1.0 - r[key] / r["turn_left_deg"] for r in rows]))  # noqa: E731
    return {"queries": len(rows), "policy": round(share("policy_turn_left_deg"), 3),
            "reference": round(share("reference_turn_left_deg"), 3), "min_turn_deg": min_turn_deg}


class ComparedPolicy:
    """``policy`` as it is, with the ``reference`` policy's chunk from the same observation recorded
    beside each of its chunks (:func:`query_record`); :meth:`take` hands the records over.

    A malformed or non-finite chunk is returned unrecorded, for QueryPolicy to refuse.
    """

    def __init__(self, policy: Any, reference: Any, executed: int = 50) -> None:
        if int(executed) < 1:
            raise ValueError(f"executed must be ≥ 1 action, got {executed}")
        self.policy, self.reference, self.executed = policy, reference, int(executed)
        self.uses_masks = bool(getattr(policy, "uses_masks", False))
        self.name = getattr(policy, "name", type(policy).__name__)
        self._pending: list[dict[str, Any]] = []

    def reset(self) -> None:
        for p in (self.policy, self.reference):
            reset = getattr(p, "reset", None)
            if reset is not None:
                reset()

    def predict(self, rgb: np.ndarray, x_t: np.ndarray, e_t: np.ndarray, masks: np.ndarray | None = None) -> np.ndarray:
        chunk = self.policy.predict(rgb, x_t, e_t, masks=masks) if self.uses_masks else self.policy.predict(rgb, x_t, e_t)
        arr = np.asarray(chunk, dtype=float)
        if arr.ndim == 2 and arr.shape[1] == 7 and np.all(np.isfinite(arr)):
            reference = np.asarray(self.reference.predict(rgb, x_t, e_t), dtype=float)
            self._pending.append(query_record(e_t, x_t, arr, reference, self.executed))
        return chunk

    def take(self) -> list[dict[str, Any]]:
        """The records since the last call (one attempt's, when called per attempt)."""
        records, self._pending = self._pending, []
        return records
