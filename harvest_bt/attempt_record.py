"""One attempt's record in ``attempts.json`` (and /episode/attempts), built from the blackboard.

Written by the RecordAttempt leaf when a branch of the tree ends an attempt, and by the run itself
when a fault halts the tree mid-attempt (a driver that raised): the attempt is then recorded as a
failure whose reason is the fault, so no attempt that was started goes missing from the figures.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from harvest_bt import blackboard as bbk


def attempt_record(read: Callable[..., Any], now: float, outcome: str, reason: str | None,
                   referee: Any = None) -> dict[str, Any]:
    """The record of the attempt the blackboard holds: target, φ, selected point, tree outcome and
    reason, duration and cycle time (from the start of detection to ``now``), its start and end on
    the run clock, and where a ``referee`` (ground truth) is present its success and approach
    success by the paper's definitions. ``read(key, default)`` reads the blackboard."""
    succeeded = outcome == "success"
    t_start = float(read(bbk.T_START, 0.0))
    record = {
        "attempt": int(read(bbk.ATTEMPT_INDEX, 0)),
        "fruit_id": read(bbk.SOURCE_ID),
        "phi": float(read(bbk.PHI, float("nan"))),
        "P_selected": np.asarray(read(bbk.P_SELECTED), float).round(5).tolist(),
        "outcome": outcome,
        "success": succeeded,
        "approach": None,
        "failure_reason": reason,
        "duration_s": round(float(now - t_start), 4),
        "t_start": round(t_start, 4),  # on the run clock, as frame stamps
        "t_end": round(float(now), 4),
    }
    if referee is not None:
        verdict = referee.judge(outcome, reason)
        record.update({k: v for k, v in verdict.items() if k != "reason"}, failure_reason=verdict["reason"])
    record["cycle_time_s"] = record["duration_s"] if record["success"] else None
    return record
