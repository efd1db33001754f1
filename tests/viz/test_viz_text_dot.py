"""Text and Graphviz views of a hand-built tree (the loader is not needed: NodeMeta is attached by hand)."""

from __future__ import annotations

import re
import shutil

import py_trees
import pytest
from py_trees.behaviours import Failure, Running, Success
from py_trees.common import ParallelPolicy, Status

from harvest_bt.tree.spec import HarvestBehaviour, NodeMeta, ParamInfo
from harvest_bt.viz import dot as dot_module
from harvest_bt.viz.dot import GraphvizMissing, render, to_dot
from harvest_bt.viz.paths import node_path, node_type, walk
from harvest_bt.viz.text import ascii_tree


class Track(HarvestBehaviour):
    """A leaf with declared parameters (only non-default ones are shown)."""

    PARAMS = {
        "T_max": ParamInfo(data_type=int, required=False, description="misses before abort", default_value=5),
        "alpha": ParamInfo(data_type=float, required=False, description="blend factor", default_value=0.5),
    }

    def update(self) -> Status:
        return Status.SUCCESS


def build_tree() -> py_trees.behaviour.Behaviour:
    """Loader-built nodes (with .hbt) mixed with plain py_trees nodes, a subtree and equal sibling names."""
    root = py_trees.composites.Sequence("Attempt", memory=True)
    root.hbt = NodeMeta("Sequence", "demo/Attempt", {"memory": True})
    track = Track("Track", T_max=7)
    track.hbt = NodeMeta("TrackTarget", "demo/Attempt/Track", {"T_max": 7, "alpha": 0.5})
    approach = py_trees.decorators.PassThrough(
        "Approach",
        py_trees.composites.Sequence("ApproachSeq", memory=False, children=[Success("Go"), Success("Go")]),
    )
    approach.hbt = NodeMeta("Subtree", "demo/Attempt/GraspOrRecover/Approach",
                            {"tree": "approach", "params": {"T_max": 3}}, subtree="approach")
    grasp = py_trees.composites.Selector(
        "GraspOrRecover", memory=False,
        children=[approach, py_trees.decorators.Retry("Recover", Failure("Retract"), num_failures=2)],
    )
    watch = py_trees.composites.Parallel("Watch", policy=ParallelPolicy.SuccessOnOne(), children=[Running("Spin")])
    root.add_children([Success("Detect"), track, grasp, watch])
    return root


EXPECTED = """\
Attempt (Sequence, memory=true)
├─ Detect (Success)
├─ Track (TrackTarget) T_max=7
├─ GraspOrRecover (Selector, memory=false)
│  ├─ Approach (Subtree) params={"T_max":3} ⇢ subtree 'approach'
│  │  └─ ApproachSeq (Sequence, memory=false)
│  │     ├─ Go (Success)
│  │     └─ Go (Success)
│  └─ Recover (Retry) num_failures=2
│     └─ Retract (Failure)
└─ Watch (Parallel, policy=SuccessOnOne)
   └─ Spin (Running)
"""


def test_paths_follow_hbt_then_names_with_sibling_suffixes() -> None:
    root = build_tree()
    paths = [path for path, _ in walk(root)]
    assert paths == [
        "demo/Attempt",
        "demo/Attempt/Detect",
        "demo/Attempt/Track",
        "demo/Attempt/GraspOrRecover",
        "demo/Attempt/GraspOrRecover/Approach",
        "demo/Attempt/GraspOrRecover/Approach/ApproachSeq",
        "demo/Attempt/GraspOrRecover/Approach/ApproachSeq/Go",
        "demo/Attempt/GraspOrRecover/Approach/ApproachSeq/Go#2",
        "demo/Attempt/GraspOrRecover/Recover",
        "demo/Attempt/GraspOrRecover/Recover/Retract",
        "demo/Attempt/Watch",
        "demo/Attempt/Watch/Spin",
    ]
    assert [node_path(node) for _, node in walk(root)] == paths
    assert node_type(root.children[2]) == "Selector"
    assert node_type(root.children[1]) == "TrackTarget"


def test_plain_tree_paths_start_at_the_root_name() -> None:
    root = py_trees.composites.Sequence("R", memory=False, children=[Success("a"), Success("a"), Success("a")])
    assert [p for p, _ in walk(root)] == ["R", "R/a", "R/a#2", "R/a#3"]


def test_ascii_tree_exact() -> None:
    assert ascii_tree(build_tree()) == EXPECTED


def test_ascii_tree_with_statuses() -> None:
    root = build_tree()
    statuses = {"demo/Attempt": Status.RUNNING, "demo/Attempt/Detect": "SUCCESS",
                "demo/Attempt/GraspOrRecover/Approach/ApproachSeq/Go#2": Status.FAILURE}
    lines = ascii_tree(root, statuses).splitlines()
    assert lines[0] == "[*] Attempt (Sequence, memory=true)"
    assert lines[1] == "├─ [✓] Detect (Success)"
    assert lines[2] == "├─ [-] Track (TrackTarget) T_max=7"
    assert lines[7] == "│  │     └─ [✕] Go (Success)"
    assert ascii_tree(root, statuses) == ascii_tree(root, statuses)  # deterministic


def test_dot_ids_tooltips_shapes_and_status_colours() -> None:
    root = build_tree()
    statuses = {"demo/Attempt": Status.RUNNING, "demo/Attempt/Detect": Status.SUCCESS,
                "demo/Attempt/Track": "FAILURE"}
    source = to_dot(root, statuses, title="demo tree")
    nodes = list(walk(root))
    for k, (path, _) in enumerate(nodes):
        line = next(ln for ln in source.splitlines() if ln.strip().startswith(f"n{k} ["))
        assert f'id="n{k}"' in line
        assert f'tooltip="{path}"' in line
    line_of = {k: next(ln for ln in source.splitlines() if ln.strip().startswith(f"n{k} [")) for k in range(len(nodes))}
    assert dot_module.STATUS_FILL[Status.RUNNING] in line_of[0]
    assert dot_module.STATUS_FILL[Status.SUCCESS] in line_of[1]
    assert dot_module.STATUS_FILL[Status.FAILURE] in line_of[2]
    assert dot_module.STATUS_FILL[Status.INVALID] in line_of[3]
    assert "→ Attempt" in line_of[0] and "shape=box" in line_of[0]
    assert "? GraspOrRecover" in line_of[3]
    assert "⇉ Watch" in line_of[10]
    assert "shape=hexagon" in line_of[8]  # the Retry decorator
    assert "T_max=7" in line_of[2]
    assert "subgraph cluster_n4" in source and "subtree 'approach'" in source
    assert "dashed" in line_of[4]
    assert 'label="demo tree"' in source
    assert source.count("->") == len(nodes) - 1


def test_dot_escapes_quotes_and_backslashes() -> None:
    root = py_trees.composites.Sequence('say "hi"\\', memory=True, children=[Success("x")])
    source = to_dot(root)
    assert 'label="→ say \\"hi\\"\\\\\\nSequence · memory=true"' in source


needs_dot = pytest.mark.skipif(shutil.which("dot") is None, reason="graphviz (dot) is not installed")


@needs_dot
def test_render_svg_keeps_node_ids() -> None:
    svg = render(to_dot(build_tree(), {"demo/Attempt": Status.RUNNING}), "svg").decode()
    assert "<svg" in svg
    ids = set(re.findall(r'<g id="(n\d+)" class="node"', svg))
    assert ids == {f"n{k}" for k in range(12)}


@needs_dot
def test_render_png() -> None:
    png = render(to_dot(build_tree()), "png")
    assert png.startswith(b"\x89PNG\r\n\x1a\n")


def test_render_without_graphviz_says_how_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(dot_module.shutil, "which", lambda name: None)
    with pytest.raises(GraphvizMissing, match="apt-get install graphviz"):
        render("digraph {}", "svg")


def test_render_rejects_unknown_format() -> None:
    with pytest.raises(ValueError):
        render("digraph {}", "pdf")
