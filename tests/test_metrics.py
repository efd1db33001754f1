"""The paper's metrics (harvest_bt.metrics) on hand-made attempt records."""

from __future__ import annotations

import math

import pytest

from harvest_bt.metrics import phi_bin, reason_kind, summarise, wilson_interval


def _attempt(success: bool, approach: bool | None, phi: float, reason: str | None = None,
             cycle: float | None = None) -> dict:
    return {"success": success, "approach": approach, "phi": phi, "failure_reason": reason,
            "cycle_time_s": cycle}


def test_reason_kind_drops_the_numbers_after_the_colon() -> None:
    assert reason_kind("IK failure: no joint solution for the TCP at [0.412, -0.1, 0.93]") == "IK failure"
    assert reason_kind("knocked off") == "knocked off"
    assert reason_kind("closed early/empty") == "closed early/empty"
    assert reason_kind(None) == "unknown"
    assert reason_kind(": odd") == ": odd"


def test_summarise_counts_rates_cycle_time_and_bins() -> None:
    attempts = [
        _attempt(True, True, 0.1, cycle=10.0),
        _attempt(True, True, 0.3, cycle=12.0),
        _attempt(False, True, 0.3, "knocked off"),
        _attempt(False, False, 0.6, "IK failure: no joint solution for the TCP at [0.1, 0.2, 0.3]"),
        _attempt(False, False, 0.8, "IK failure: no joint solution found for the goal [0.4, 0.5, 0.6]"),
        _attempt(False, None, math.nan, "budget exceeded"),
    ]
    s = summarise(attempts)
    assert s["attempts"] == 6 and s["successes"] == 2
    assert s["success_rate"] == pytest.approx(2 / 6)
    assert s["approach_rate"] == pytest.approx(3 / 5)  # the None approach is not counted
    assert s["mean_cycle_time_s"] == pytest.approx(11.0)  # over successes only
    assert s["failure_reasons"] == {"knocked off": 1, "IK failure": 2, "budget exceeded": 1}
    assert [b["attempts"] for b in s["by_occlusion"]] == [1, 2, 1, 1]  # the NaN φ is in no bin
    assert [b["success_rate"] for b in s["by_occlusion"]] == [1.0, 0.5, 0.0, 0.0]


def test_phi_bin_edges() -> None:
    assert [phi_bin(x) for x in (0.0, 0.2499, 0.25, 0.5, 0.75, 1.0)] == [0, 0, 1, 2, 3, 3]
    assert phi_bin(math.nan) is None and phi_bin(1.01) is None


def test_summarise_without_successes_has_no_cycle_time() -> None:
    s = summarise([_attempt(False, False, 0.1, "knocked off")])
    assert s["mean_cycle_time_s"] is None and s["success_rate"] == 0.0


def test_wilson_interval_hand_computed() -> None:
    # 85 of 100: centre (85 + 1.96²/2) / (100 + 1.96²) = 0.8371, half-width
    # 1.96·sqrt(0.85·0.15/100 + 1.96²/40000) / (1 + 1.96²/100) = 0.0699
    lo, hi = wilson_interval(85, 100)
    assert lo == pytest.approx(0.7672, abs=1e-4) and hi == pytest.approx(0.9069, abs=1e-4)
    # at 0 of n the interval starts at 0 and is not empty: [0, z²/(n + z²)]
    assert wilson_interval(0, 2) == pytest.approx((0.0, 1.96 ** 2 / (2 + 1.96 ** 2)))
    lo, hi = wilson_interval(13, 13)
    assert hi == pytest.approx(1.0) and lo == pytest.approx(13 / (13 + 1.96 ** 2))
    assert wilson_interval(0, 0) is None
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_summarise_gives_the_success_interval_overall_and_per_bin() -> None:
    s = summarise([_attempt(True, True, 0.1, cycle=10.0), _attempt(False, True, 0.1, "knocked off")])
    assert s["success_ci95"] == pytest.approx(list(wilson_interval(1, 2)))
    assert s["by_occlusion"][0]["success_ci95"] == pytest.approx(list(wilson_interval(1, 2)))
    assert s["by_occlusion"][1]["success_ci95"] is None
