"""The paper's metrics over attempt records (Section IV-B, Tables I and II).

Success and approach success are fractions of attempts; cycle time is averaged over successful
attempts only (undefined without one). Table II bins attempts by the occlusion index φ at selection.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

PHI_BINS: tuple[tuple[float, float], ...] = ((0.0, 0.25), (0.25, 0.5), (0.5, 0.75), (0.75, 1.0))


def _rate(values: list[bool | None]) -> float | None:
    known = [bool(v) for v in values if v is not None]
    return sum(known) / len(known) if known else None


def phi_bin(phi: float) -> int | None:
    """Index of the Table II bin of ``phi`` ([0,.25), [.25,.5), [.5,.75), [.75,1]); None if undefined."""
    if phi != phi:  # NaN
        return None
    for i, (lo, hi) in enumerate(PHI_BINS):
        if lo <= phi < hi or (i == len(PHI_BINS) - 1 and phi == hi):
            return i
    return None


def reason_kind(reason: Any) -> str:
    """The kind of a failure reason: its text before the first ": " ("IK failure: no joint solution
    for the TCP at [x, y, z]" → "IK failure"), so that reasons carrying a pose or a value are
    counted together; the full text stays in the per-attempt records."""
    text = "unknown" if reason is None else str(reason)
    return text.split(": ", 1)[0].strip() or text


def summarise(attempts: list[dict[str, Any]]) -> dict[str, Any]:
    """Success, approach success, mean cycle time over successes, failure reasons counted by kind
    (:func:`reason_kind`), and by φ bin."""
    cycle_times = [a["cycle_time_s"] for a in attempts if a["success"] and a.get("cycle_time_s") is not None]
    by_bin = []
    for i, (lo, hi) in enumerate(PHI_BINS):
        group = [a for a in attempts if phi_bin(a["phi"]) == i]
        by_bin.append({"phi_range": [lo, hi], "attempts": len(group),
                       "success_rate": _rate([a["success"] for a in group]),
                       "approach_rate": _rate([a["approach"] for a in group])})
    return {
        "attempts": len(attempts),
        "successes": sum(1 for a in attempts if a["success"]),
        "success_rate": _rate([a["success"] for a in attempts]),
        "approach_rate": _rate([a["approach"] for a in attempts]),
        "mean_cycle_time_s": sum(cycle_times) / len(cycle_times) if cycle_times else None,
        "failure_reasons": dict(Counter(reason_kind(a["failure_reason"]) for a in attempts if not a["success"])),
        "by_occlusion": by_bin,
    }


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.0f}%"


def format_summary(summary: dict[str, Any]) -> str:
    """The summary as a few human-readable lines."""
    ct = summary["mean_cycle_time_s"]
    lines = [
        f"attempts {summary['attempts']}, success {_pct(summary['success_rate'])}, "
        f"approach success {_pct(summary['approach_rate'])}, "
        f"mean cycle time {'n/a' if ct is None else f'{ct:.1f} s'} (over successes)",
    ]
    if summary["failure_reasons"]:
        lines.append("failures: " + ", ".join(f"{r} ×{n}" for r, n in sorted(summary["failure_reasons"].items())))
    cells = [f"φ∈[{b['phi_range'][0]:.2f},{b['phi_range'][1]:.2f}{']' if b['phi_range'][1] == 1.0 else ')'}: "
             f"{b['attempts']} att, {_pct(b['success_rate'])}" for b in summary["by_occlusion"]]
    lines.append("by occlusion: " + "; ".join(cells))
    return "\n".join(lines)
