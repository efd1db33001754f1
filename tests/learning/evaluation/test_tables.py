"""Tables I and II (harvest_bt.learning.evaluation.tables): the figures' formatting, the Markdown with
its intervals and dashes, the CSV's interval columns, the files written."""

from __future__ import annotations

import csv
import json

import pytest

from harvest_bt.learning.evaluation import tables as tb
from harvest_bt.learning.evaluation.evaluate import MethodResult


def _attempt(success: bool, phi: float, cycle: float | None = None, reason: str | None = "closed_early") -> dict:
    return {"success": success, "approach": True, "phi": phi, "cycle_time_s": cycle if success else None,
            "failure_reason": None if success else reason}


def test_markdown_dash_for_undefined_cycle_time(tmp_path):
    methods = {"act-rgb": MethodResult("act-rgb", "ckpt", attempts=[_attempt(False, 0.1), _attempt(False, 0.6)]),
               "hp-act": MethodResult("hp-act", "ckpt2", attempts=[_attempt(True, 0.1, 11.64), _attempt(False, 0.8)])}
    md = tb.table1_markdown(methods, cases=2)
    # Wilson 95 % intervals: 0 of 2 → 0–66 %, 1 of 2 → 9–91 %, 1 of 1 → 21–100 %
    assert "| act-rgb | 0 | 0–66 | 100 | — | 2 | closed_early ×2 |" in md
    assert "| hp-act | 50 | 9–91 | 100 | 11.6 | 2 | closed_early ×1 |" in md
    t2 = tb.table2_markdown(methods)
    assert "| φ ∈ [0.00, 0.25) | 100 | 21–100 | 100 | 11.6 | 1 |" in t2
    assert "| φ ∈ [0.25, 0.50) | — | — | — | — | 0 |" in t2
    files = tb.write_tables(methods, tmp_path, cases=2)
    assert all(p.exists() for p in files.values())
    assert json.loads(files["table1_json"].read_text())["methods"][0]["mean_cycle_time_s"] is None
    rows = list(csv.DictReader(files["table1_csv"].open()))
    assert float(rows[1]["success_ci95_low"]) == pytest.approx(0.0945, abs=1e-4)
    assert float(rows[1]["success_ci95_high"]) == pytest.approx(0.9055, abs=1e-4)
    bins = list(csv.DictReader(files["table2_csv"].open()))
    assert bins[1]["success_ci95_low"] == "" and bins[1]["attempts"] == "0"  # no attempts: no interval


def test_formatting():
    assert tb.fmt_pct(0.88) == "88" and tb.fmt_pct(0.885) == "88.5" and tb.fmt_pct(None) == "—"
    assert tb.fmt_interval([0.7672, 0.9069]) == "77–91" and tb.fmt_interval(None) == "—"
    assert tb.fmt_s(21.54) == "21.5" and tb.fmt_s(None) == "—"
    assert tb.seed_text([0, 2]) == "0,2" and tb.seed_text(3) == "3"
