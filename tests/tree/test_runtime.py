"""A fault inside a leaf halts the tree cleanly: running nodes terminated, drivers stopped, the error
names the tree and the node path, and the dumps are still written."""

from __future__ import annotations

import json

import numpy as np
import py_trees

from conftest import PROFILE_PARAMS, mock_drivers
from harvest_bt.run import run_tree


class ExplodingPolicy:
    name = "exploding"

    def __init__(self, after: int) -> None:
        self.calls, self.after = 0, after

    def reset(self):
        pass

    def predict(self, rgb, x_t, e_t):
        self.calls += 1
        if self.calls > self.after:
            raise RuntimeError("policy server went away")
        chunk = np.zeros((100, 7))
        chunk[:, 0] = 0.005
        chunk[:, 6] = 1.0
        return chunk


def test_exception_in_a_leaf_halts_the_tree_and_stops_the_drivers(library, tmp_path):
    drivers = mock_drivers()
    drivers.policy = ExplodingPolicy(after=1)
    report = run_tree(library, "harvest", drivers, out_dir=tmp_path, overrides=dict(PROFILE_PARAMS))
    err = report.error
    assert err is not None and err.tree == "harvest"
    assert err.path.endswith("/Cycle/QueryPolicy") and err.path.startswith("harvest/")
    assert "policy server went away" in str(err) and isinstance(err.error, RuntimeError)
    assert drivers.arm.stopped
    assert report.result.status == py_trees.common.Status.FAILURE
    assert report.end_reason.startswith("fault: tree 'harvest': node 'harvest/")
    # nothing is left running, and what ran is on disk
    last = json.loads((tmp_path / "ticks.jsonl").read_text().splitlines()[-1])
    assert "RUNNING" in last["status"].values()  # the tick that raised
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["end_reason"].startswith("fault:")
    assert (tmp_path / "replay.html").exists()


def test_halt_terminates_every_running_node(library):
    from harvest_bt.runtime import TreeRunner

    drivers = mock_drivers()
    root = library.build("harvest", overrides=dict(PROFILE_PARAMS))
    runner = TreeRunner(root, drivers, "harvest")
    runner.setup()
    for _ in range(5):
        root.tick_once()
    assert any(n.status == py_trees.common.Status.RUNNING for n in root.iterate())
    runner.halt()
    assert all(n.status == py_trees.common.Status.INVALID for n in root.iterate())
    assert drivers.arm.stopped
