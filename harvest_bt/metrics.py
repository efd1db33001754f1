"""The paper's metrics over attempt records (Section IV-B, Tables I and II).

Success and approach success are fractions of attempts; cycle time is averaged over successful
attempts only (undefined without one). Table II bins attempts by the occlusion index φ at selection.
Each success rate comes with its 95 % Wilson score interval: 100 attempts at 85 % span 77–91 %, so
two such figures a few points apart are not yet a difference.
"""

from __future__ import annotations

from collections import Counter
from math import sqrt
from typing import Any

PHI_BINS: tuple[tuple[float, float], ...] = ((0.0, 0.25), (0.25, 0.5), (0.5, 0.75), (0.75, 1.0))


def _rate(values: list[bool | None]) -> float | None:
    known = [bool(v) for v in values if v is not None]
    return sum(known) / len(known) if known else None


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float] | None:
    """The Wilson score interval of a binomial rate (Wilson 1927; z = 1.96: 95 %); None without trials.

    Unlike the normal approximation p ± z·sqrt(p(1−p)/n) it stays inside [0, 1] and is not empty at
    0 or n successes, where evaluations of a few dozen attempts often sit."""
    if n <= 0:
        return None
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be in 0..{n}, got {successes}")
    p, z2 = successes / n, z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def _success_interval(attempts: list[dict[str, Any]]) -> list[float] | None:
    interval = wilson_interval(sum(1 for a in attempts if a["success"]), len(attempts))
    return None if interval is None else list(interval)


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
    """Success (with its 95 % interval, :func:`wilson_interval`), approach success, mean cycle time
    over successes, failure reasons counted by kind (:func:`reason_kind`), and by φ bin."""
    cycle_times = [a["cycle_time_s"] for a in attempts if a["success"] and a.get("cycle_time_s") is not None]
    by_bin = []
    for i, (lo, hi) in enumerate(PHI_BINS):
        group = [a for a in attempts if phi_bin(a["phi"]) == i]
        by_bin.append({"phi_range": [lo, hi], "attempts": len(group),
                       "success_rate": _rate([a["success"] for a in group]),
                       "approach_rate": _rate([a["approach"] for a in group]),
                       "success_ci95": _success_interval(group)})
    return {
        "attempts": len(attempts),
        "successes": sum(1 for a in attempts if a["success"]),
        "success_rate": _rate([a["success"] for a in attempts]),
        "success_ci95": _success_interval(attempts),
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
