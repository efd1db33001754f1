"""Checkpoint sweeps (harvest_bt.learning.evaluation.sweep): a run's saved checkpoints as methods,
and the success-against-step table and plot."""

from __future__ import annotations

import json
import os

import cv2
import pytest

from harvest_bt.learning.evaluation.evaluate import MethodResult, parse_methods
from harvest_bt.learning.evaluation.sweep import write_sweep


def _run(root, steps):
    for step in steps:
        (root / "checkpoints" / f"{step:06d}" / "pretrained_model").mkdir(parents=True)
    os.symlink(f"{steps[-1]:06d}", root / "checkpoints" / "last")
    return root


def test_run_prefix_and_globs_name_every_saved_checkpoint_by_its_step(tmp_path):
    run = _run(tmp_path / "mine", [2000, 500, 1000])
    (run / "checkpoints" / "000750").mkdir()     # a step folder without weights (cut short) is skipped
    methods = parse_methods(f"run:{run},demonstrator")
    assert methods == {"mine@500": str(run / "checkpoints" / "000500"),
                       "mine@1000": str(run / "checkpoints" / "001000"),
                       "mine@2000": str(run / "checkpoints" / "002000"), "demonstrator": None}
    globbed = parse_methods(f"{run}/checkpoints/00[01]*")
    assert list(globbed) == ["mine@500", "mine@1000"]
    assert list(parse_methods(f"{run}/checkpoints/*")) == ["mine@500", "mine@1000", "mine@2000"]  # not `last`
    with pytest.raises(ValueError, match="is not a training run"):
        parse_methods(f"run:{tmp_path}")
    with pytest.raises(ValueError, match="no checkpoint folder matches"):
        parse_methods(f"{tmp_path}/nothing-*")
    with pytest.raises(ValueError, match="given twice"):
        parse_methods(f"run:{run},run:{run}")


def _result(name, outcomes):
    rows = [{"attempt": i + 1, "success": ok, "approach": True, "outcome": "success" if ok else "knocked off",
             "failure_reason": None if ok else "knocked off", "cycle_time_s": 10.0, "phi": 0.1}
            for i, ok in enumerate(outcomes)]
    return MethodResult(name=name, spec="x", attempts=rows)


def test_a_sweep_writes_success_against_step_and_nothing_without_one(tmp_path):
    methods = {"mine@1000": _result("mine@1000", [True, False, False, True]),
               "mine@500": _result("mine@500", [False] * 4), "mine@2000": _result("mine@2000", [True] * 4),
               "other@1000": _result("other@1000", [True, True, False, False]),
               "demonstrator": _result("demonstrator", [True] * 4)}
    files = write_sweep(methods, tmp_path, cases=4)
    rows = json.loads(files["json"].read_text())["rows"]
    assert [(r["run"], r["step"], r["success_rate"]) for r in rows] == [
        ("mine", 500, 0.0), ("mine", 1000, 0.5), ("mine", 2000, 1.0), ("other", 1000, 0.5)]
    assert "| mine | 1000 | 50 |" in files["md"].read_text()
    assert files["csv"].read_text().splitlines()[0].startswith("run,step,method,status,success_rate")
    image = cv2.imread(str(files["png"]))
    assert image is not None and image.shape == (480, 900, 3) and image.std() > 5
    assert write_sweep({"demonstrator": methods["demonstrator"]}, tmp_path / "none", cases=4) == {}
