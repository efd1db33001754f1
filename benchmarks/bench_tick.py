"""Framework overhead per tick: the harvest tree as harvest-bt builds and runs it vs. a bare py_trees
tree of the same shape and node count (issue goal: at most 1.5x).

Both trees get the same scripted leaves, so only the framework differs: in ours, leaves keep their
classes (blackboard clients for their declared keys) and nodes carry the loader's metadata; the
bare tree is plain py_trees composites, decorators and behaviours. Both are ticked with
``tick_once``, as the runner ticks (faults are attributed from the traceback afterwards, at no cost
per tick; ``--behaviour-tree`` times ours through ``py_trees.trees.BehaviourTree.tick`` instead, which
the runner does not use for its cost). The script loops Algorithm 1's inner cycle (Detect, BuildCandidates, TrackTarget,
QueryPolicy succeed; ExecuteChunk runs k ticks; GraspCompleted fails), the steady state of a run.
It also times one whole episode of the harvest tree on the mock profile, real leaves included.

Run: .venv/bin/python benchmarks/bench_tick.py
"""

from __future__ import annotations

import os
import statistics
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import py_trees  # noqa: E402

from harvest_bt.run import fresh_blackboard, run_tree  # noqa: E402
from harvest_bt.tree.controls import Timeout  # noqa: E402
from harvest_bt.tree.loader import TreeLibrary  # noqa: E402

S = py_trees.common.Status
K = 50


def scripted_update(type_name: str):
    """The status program of one leaf type in the steady-state cycle."""
    if type_name == "GraspCompleted":
        return lambda self: S.FAILURE
    if type_name == "ExecuteChunk":
        def update(self):
            self._n = getattr(self, "_n", 0) + 1
            if self._n >= K:
                self._n = 0
                return S.SUCCESS
            return S.RUNNING
        return update
    return lambda self: S.SUCCESS


class BareLeaf(py_trees.behaviour.Behaviour):
    def __init__(self, name: str, type_name: str) -> None:
        super().__init__(name=name)
        self._update = scripted_update(type_name)

    def update(self):
        return self._update(self)


def bare_copy(node: py_trees.behaviour.Behaviour) -> py_trees.behaviour.Behaviour:
    """The same shape from plain py_trees classes."""
    if isinstance(node, py_trees.composites.Sequence):
        return py_trees.composites.Sequence(node.name, memory=node.memory, children=[bare_copy(c) for c in node.children])
    if isinstance(node, py_trees.composites.Selector):
        return py_trees.composites.Selector(node.name, memory=node.memory, children=[bare_copy(c) for c in node.children])
    if isinstance(node, Timeout):
        return py_trees.decorators.Timeout(node.name, bare_copy(node.decorated), duration=1e9)
    if isinstance(node, py_trees.decorators.Repeat):
        return py_trees.decorators.Repeat(node.name, bare_copy(node.decorated), num_success=-1)
    if isinstance(node, py_trees.decorators.Retry):
        return py_trees.decorators.Retry(node.name, bare_copy(node.decorated), num_failures=node.num_failures)
    if isinstance(node, py_trees.decorators.Decorator):
        return type(node)(node.name, bare_copy(node.decorated))
    if node.children:
        raise TypeError(f"no bare equivalent for {type(node).__name__}")
    return BareLeaf(node.name, node.hbt.type_name)


def framework_tree(library: TreeLibrary) -> py_trees.behaviour.Behaviour:
    root = library.build("harvest", overrides={"k": K, "attempt_budget": 1e9})
    for node in root.iterate():
        if not node.children:
            node.update = scripted_update(node.hbt.type_name).__get__(node)
            node.initialise = BareLeaf.initialise.__get__(node)
            node.terminate = BareLeaf.terminate.__get__(node)
    return root


def time_ticks(tick, ticks: int) -> float:
    for _ in range(200):
        tick()
    t0 = time.perf_counter()
    for _ in range(ticks):
        tick()
    return (time.perf_counter() - t0) / ticks


def main() -> None:
    library = TreeLibrary.load()
    fresh_blackboard()
    ours_root = framework_tree(library)
    bare_root = bare_copy(ours_root)
    n_nodes = sum(1 for _ in ours_root.iterate())
    assert n_nodes == sum(1 for _ in bare_root.iterate())
    ours_tick = ours_root.tick_once
    if "--behaviour-tree" in sys.argv:
        ours_tick = py_trees.trees.BehaviourTree(ours_root).tick
    ours, bare = [], []
    for _ in range(7):
        ours.append(time_ticks(ours_tick, 5000))
        bare.append(time_ticks(bare_root.tick_once, 5000))
    o, b = statistics.median(ours), statistics.median(bare)
    print(f"harvest tree, {n_nodes} nodes, steady-state cycle (k={K}): "
          f"harvest-bt {o * 1e6:.1f} us/tick, bare py_trees {b * 1e6:.1f} us/tick, ratio {o / b:.2f}x")

    from harvest_bt.drivers.profiles import load_profile

    profile = load_profile("mock")
    walls = []
    for _ in range(3):
        drivers = profile.build()
        report = run_tree(library, "harvest", drivers, overrides=profile.params)
        walls.append(report.wall_time_s)
    wall = statistics.median(walls)
    print(f"whole mock episode (harvest, real leaves, no dumps): {report.result.ticks} ticks, "
          f"{report.sim_time_s:.1f} s run clock in {wall:.2f} s wall, {wall / report.result.ticks * 1e3:.2f} ms/tick")


if __name__ == "__main__":
    main()
