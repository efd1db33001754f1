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


class _Helpful(py_trees.behaviour.Behaviour):
    """Raises from a helper its update calls (or from setup / terminate)."""

    def __init__(self, name, where):
        super().__init__(name)
        self.where = where

    def setup(self, **kwargs):
        if self.where == "setup":
            raise ValueError("no camera")

    def _helper(self):
        raise ZeroDivisionError("in a helper")

    def update(self):
        if self.where == "update":
            self._helper()
        return py_trees.common.Status.RUNNING

    def terminate(self, new_status):
        if self.where == "terminate" and new_status == py_trees.common.Status.INVALID:
            raise KeyError("terminate")


class _StopSpy:
    def __init__(self):
        self.stopped = 0

    def stop(self):
        self.stopped += 1


def _tree(where):
    from harvest_bt.tree.spec import NodeMeta

    leaf = _Helpful("Leaf", where)
    leaf.hbt = NodeMeta("Helpful", "t/Seq/Leaf")
    root = py_trees.composites.Sequence("Seq", memory=True, children=[py_trees.behaviours.Success("Ok"), leaf])
    return root, leaf


def test_a_fault_is_attributed_to_the_node_whose_method_raised_and_no_method_is_replaced():
    from harvest_bt.interfaces import Drivers
    from harvest_bt.runtime import TreeRunner

    for where, phase, kind in (("update", "update", ZeroDivisionError), ("setup", "setup", ValueError)):
        root, leaf = _tree(where)
        spy = _StopSpy()
        result = TreeRunner(root, Drivers(clock=None, arm=spy), "t").run(max_ticks=5)
        assert (result.error.path, result.error.phase, type(result.error.error)) == ("t/Seq/Leaf", phase, kind)
        assert spy.stopped == 1
        assert not {"initialise", "update", "terminate"} & set(vars(leaf))  # nothing patched onto the node


def test_a_terminate_that_raises_while_halting_still_stops_the_drivers(caplog):
    from harvest_bt.interfaces import Drivers
    from harvest_bt.runtime import TreeRunner

    root, _ = _tree("terminate")
    spy = _StopSpy()
    result = TreeRunner(root, Drivers(clock=None, arm=spy), "t").run(max_ticks=3)
    assert result.stopped_by_limit and spy.stopped == 1
    assert "node 't/Seq/Leaf' raised in terminate: KeyError" in caplog.text
