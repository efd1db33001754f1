"""The YAML tree loader: format features, node metadata, overrides, the search path, and that the
built trees tick as py_trees trees. Uses test-only leaves in a fresh registry with the built-ins."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import py_trees
import pytest
from py_trees.common import Status

from harvest_bt.tree import sources
from harvest_bt.tree.controls import RecoveryNode, Timeout
from harvest_bt.tree.errors import TreeLoadError
from harvest_bt.tree.loader import TreeLibrary, default_tree_paths
from harvest_bt.tree.registry import Registry
from harvest_bt.tree.spec import NodeMeta
from standins import Boom, Detect, Scripted, Shaped, TrackTarget, standin_registry

FIXTURES = Path(__file__).parent / "fixtures" / "trees"


@pytest.fixture(autouse=True)
def clean_blackboard() -> None:
    py_trees.blackboard.Blackboard.clear()


@pytest.fixture
def registry() -> Registry:
    return standin_registry(Detect, TrackTarget, Scripted, Shaped, Boom)


@pytest.fixture
def library(registry: Registry) -> TreeLibrary:
    return TreeLibrary.load([FIXTURES], registry)


def by_path(root: py_trees.behaviour.Behaviour) -> dict[str, py_trees.behaviour.Behaviour]:
    return {node.hbt.path: node for node in root.iterate()}


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


# ---------------------------------------------------------------------------------------------
# format


def test_names_descriptions_files_and_params_files(library: TreeLibrary) -> None:
    assert library.names() == ["approach", "cycles", "deliver", "guarded", "harvest", "loop", "parallel", "rotate"]
    assert library.description("harvest") == "test harvest loop"
    assert library.description("approach") == ""
    assert library.file_of("deliver") == (FIXTURES / "deliver.yaml").resolve()


def test_includes_merge_first_and_own_params_win(library: TreeLibrary) -> None:
    assert library.params_of("harvest") == {"T_max": 5, "alpha": 0.7, "budget": 10, "first": "RUNNING"}
    assert library.params_of("deliver") == {"T_max": 9}


def test_bare_string_nodes_and_settings(library: TreeLibrary) -> None:
    root = library.build("harvest")
    assert isinstance(root, py_trees.composites.Sequence) and root.memory is True
    assert root.name == "Attempt"
    first, track = root.children[0], root.children[1]
    assert isinstance(first, Detect) and first.name == "Detect" and first.params == {"c_min": 0.5}
    assert isinstance(track, TrackTarget) and track.params == {"T_max": 5, "alpha": 0.7, "tau_iou": 0.3}
    assert root.children[4].params == {"c_min": 1.0} and isinstance(root.children[4].params["c_min"], float)


def test_refs_resolve_inside_lists_and_in_the_defining_files_scope(library: TreeLibrary) -> None:
    cycles = library.build("cycles")
    assert isinstance(cycles, Timeout) and cycles.duration == 10.0
    assert cycles.decorated.params == {"script": ["RUNNING", "SUCCESS"], "tag": [5, 0.7]}
    deliver = library.build("deliver")
    assert deliver.children[0].params["T_max"] == 9


def test_subtree_nodes_are_pass_throughs_with_the_referenced_root(library: TreeLibrary) -> None:
    nodes = by_path(library.build("harvest"))
    approach = nodes["harvest/Attempt/approach"]
    assert isinstance(approach, py_trees.decorators.PassThrough) and approach.name == "approach"
    assert approach.hbt.type_name == "Subtree" and approach.hbt.subtree == "approach"
    assert approach.hbt.params == {"tree": "approach", "params": {"T_max": 0}}
    assert approach.decorated.name == "Approach"
    deliver = nodes["harvest/Attempt/Deliver"]
    assert deliver.name == "Deliver" and deliver.hbt.subtree == "deliver"


def test_subtree_overrides_propagate_into_nested_subtrees(library: TreeLibrary) -> None:
    nodes = by_path(library.build("harvest"))
    # harvest → approach {T_max: 0} → cycles: the override reaches the nested subtree
    assert nodes["harvest/Attempt/approach/Approach/Track"].params["T_max"] == 0
    assert nodes["harvest/Attempt/approach/Approach/cycles/Timeout/Scripted"].params["tag"] == [0, 0.7]
    # harvest → deliver → approach {T_max: $T_max}: "$T_max" resolved in the caller's (deliver.yaml) scope
    assert nodes["harvest/Attempt/Deliver/Sequence/approach/Approach/Track"].params["T_max"] == 9
    # built alone, the trees use their file's params
    assert by_path(library.build("approach"))["approach/Approach/Track"].params["T_max"] == 5


def test_build_overrides_act_at_the_top_and_propagate(library: TreeLibrary) -> None:
    nodes = by_path(library.build("harvest", {"T_max": 2, "alpha": 0.25}))
    assert nodes["harvest/Attempt/TrackTarget"].params == {"T_max": 2, "alpha": 0.25, "tau_iou": 0.3}
    assert nodes["harvest/Attempt/approach/Approach/Track"].params["T_max"] == 0     # inner override wins
    assert nodes["harvest/Attempt/Deliver/Sequence/TrackTarget"].params["T_max"] == 2  # outer reaches other files


def test_build_rejects_unknown_overrides_and_values_they_make_invalid(library: TreeLibrary) -> None:
    with pytest.raises(TreeLoadError) as info:
        library.build("harvest", {"T_mx": 2})
    assert str(info.value).endswith("tree 'harvest' has no parameter 'T_mx' to override (did you mean 'T_max'?)")
    with pytest.raises(TreeLoadError) as info:
        library.build("harvest", {"T_max": "five"})
    assert {e.message for e in info.value.errors} == {"parameter 'T_max' expects int, got str 'five' (from '$T_max')"}
    assert [e.path for e in info.value.errors] == [   # every node the override reaches, sorted by location
        "harvest/Attempt/Deliver/Sequence/TrackTarget",
        "harvest/Attempt/TrackTarget",
        "harvest/Attempt/Deliver/Sequence/approach/Approach/Track",
    ]


def test_unknown_tree_name(library: TreeLibrary) -> None:
    with pytest.raises(TreeLoadError, match=r"unknown tree 'harvst' \(did you mean 'harvest'\?\)"):
        library.build("harvst")
    with pytest.raises(TreeLoadError):
        library.description("nope")


def test_node_meta_paths_lines_and_sibling_suffixes(library: TreeLibrary) -> None:
    root = library.build("harvest")
    file = str(FIXTURES / "harvest.yaml")
    assert root.hbt == NodeMeta("Sequence", "harvest/Attempt", {"memory": True}, file, 9, 7)
    assert root.children[0].hbt == NodeMeta("Detect", "harvest/Attempt/Detect", {"c_min": 0.5}, file, 13, 13)
    assert root.children[4].hbt.path == "harvest/Attempt/Detect#2"
    assert (root.children[4].hbt.line, root.children[4].hbt.col) == (17, 13)
    approach = root.children[2]
    assert (approach.hbt.line, approach.hbt.col) == (15, 13)
    assert approach.decorated.hbt.path == "harvest/Attempt/approach/Approach"
    assert (approach.decorated.hbt.line, approach.decorated.hbt.col) == (20, 7)   # in the tree that defines it
    assert all(isinstance(node.hbt, NodeMeta) for node in root.iterate())


def test_build_returns_fresh_instances(library: TreeLibrary) -> None:
    one, two = library.build("harvest"), library.build("harvest")
    ids_one, ids_two = {id(n) for n in one.iterate()}, {id(n) for n in two.iterate()}
    assert not ids_one & ids_two
    assert [n.hbt.path for n in one.iterate()] == [n.hbt.path for n in two.iterate()]
    assert one.hbt is not two.hbt
    one.children[1].params["T_max"] = 99
    assert two.children[1].params["T_max"] == 5


def test_leaf_constructor_failure_is_a_located_error_at_build(registry: Registry, tmp_path: Path) -> None:
    file = write(tmp_path / "boom.yaml", "trees:\n  t:\n    root:\n      Sequence:\n        memory: true\n"
                                         "        children: [Detect, Boom, Boom]\n")
    library = TreeLibrary.load([file], registry)    # validation instantiates nothing
    with pytest.raises(TreeLoadError) as info:
        library.build("t")
    assert [str(e) for e in info.value.errors] == [
        f"{file}:6:28: t/Sequence/Boom: cannot build Boom: no camera configured",
        f"{file}:6:34: t/Sequence/Boom#2: cannot build Boom: no camera configured",
    ]


def test_check_builds_reports_every_faulty_node_of_every_tree(registry: Registry, tmp_path: Path) -> None:
    """validate's constructor check: each distinct node built once, its fault reported wherever it is."""
    file = write(tmp_path / "boom.yaml",
                 "trees:\n  t:\n    root:\n      Sequence:\n        memory: true\n"
                 "        children: [Detect, Boom, Subtree: {tree: u}]\n"
                 "  u:\n    root: {Sequence: {memory: false, children: [Boom]}}\n")
    library = TreeLibrary.load([file], registry)
    with pytest.raises(TreeLoadError) as info:
        library.check_builds()
    assert [str(e) for e in info.value.errors] == [
        f"{file}:6:28: t/Sequence/Boom: cannot build Boom: no camera configured",
        f"{file}:8:49: u/Sequence/Boom: cannot build Boom: no camera configured",  # once, reached twice
    ]
    fine = write(tmp_path / "fine.yaml", "trees:\n  t:\n    root: {Sequence: {memory: true, children: [Detect]}}\n")
    TreeLibrary.load([fine], registry).check_builds()


def test_check_builds_passes_the_children_names_a_constructor_reads(tmp_path: Path) -> None:
    """Parallel's success_on_selected looks its selected children up by name at construction."""
    file = write(tmp_path / "par.yaml",
                 "trees:\n  t:\n    root:\n      Parallel:\n        policy: success_on_selected\n"
                 "        selected: [B]\n        children: [Detect: {name: A}, MoveHome: {name: B}]\n")
    library = TreeLibrary.load([file])
    library.check_builds()
    library.build("t")


def test_parameter_types_are_checked_and_converted(registry: Registry, tmp_path: Path) -> None:
    good = write(tmp_path / "good.yaml",
                 "trees:\n  t:\n    root: {Shaped: {offset: [1, 2.5], gain: 2, mode: null, table: {a: [1]}}}\n")
    params = TreeLibrary.load([good], registry).build("t").params
    assert params == {"offset": (1.0, 2.5), "gain": 2, "mode": None, "table": {"a": [1]}}
    assert type(params["table"]) is dict and type(params["table"]["a"]) is list    # plain values, no marks
    bad = write(tmp_path / "bad.yaml",
                "trees:\n  t:\n    root: {Shaped: {offset: [x], gain: '2', mode: 3, table: [1]}}\n")
    with pytest.raises(TreeLoadError) as info:
        TreeLibrary.load([bad], registry)
    assert [e.message for e in info.value.errors] == [
        "parameter 'offset' expects list of float, got list ['x']",
        "parameter 'gain' expects int or float, got str '2'",
        "parameter 'mode' expects str or null, got int 3",
        "parameter 'table' expects mapping, got list [1]",
    ]


def test_same_file_given_twice_is_loaded_once(registry: Registry) -> None:
    library = TreeLibrary.load([FIXTURES, FIXTURES / "harvest.yaml", str(FIXTURES / "." / "deliver.yaml")], registry)
    assert "harvest" in library.names()


def test_parallel_selected_must_name_children(registry: Registry, tmp_path: Path) -> None:
    file = write(tmp_path / "p.yaml", "trees:\n  p:\n    root:\n      Parallel:\n        policy: success_on_selected\n"
                                      "        selected: [Fats]\n        children: [{Detect: {name: Fast}}, Detect]\n")
    with pytest.raises(TreeLoadError) as info:
        TreeLibrary.load([file], registry)
    assert [str(e) for e in info.value.errors] == [
        f"{file}:6:19: p/Parallel: selected child 'Fats' is not a child of this Parallel (did you mean 'Fast'?)"]


def test_default_tree_paths_and_harvest_bt_tree_path(registry: Registry, tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    shipped = tmp_path / "shipped"
    shipped.mkdir()
    (shipped / "profiles").mkdir()
    write(shipped / "profiles" / "sim.yaml", "not: a tree file")     # trees/profiles/ is not scanned
    write(shipped / "base.yaml", "trees:\n  base:\n    root: Detect\n")
    single = write(tmp_path / "single.yaml", "trees:\n  single:\n    root: TrackTarget\n")
    monkeypatch.setattr(sources, "shipped_trees_dir", lambda: shipped)
    monkeypatch.setenv("HARVEST_BT_TREE_PATH", f"{FIXTURES}{os.pathsep}{single}")
    assert default_tree_paths() == [shipped, FIXTURES, single]
    library = TreeLibrary.load(registry=registry)
    assert {"base", "single", "harvest"} <= set(library.names())


def test_shipped_trees_dir_is_the_harvest_bt_trees_package() -> None:
    shipped = sources.shipped_trees_dir()
    assert shipped is None or shipped.name == "trees"


def test_btcpp_tags(registry: Registry) -> None:
    def tag(type_name: str, **params: Any) -> str:
        spec = registry.get(type_name)
        assert spec is not None
        return spec.btcpp_tag_of(params)

    assert tag("Sequence", memory=True) == "Sequence"
    assert tag("Sequence", memory=False) == "ReactiveSequence"
    assert tag("Selector", memory=True) == "Fallback"
    assert tag("Selector", memory=False) == "ReactiveFallback"
    assert [tag(t) for t in ("Retry", "OneShot", "Recovery", "FailureIsSuccess", "SuccessIsFailure", "PassThrough")] \
        == ["RetryUntilSuccessful", "RunOnce", "RecoveryNode", "ForceSuccess", "ForceFailure", "PassThrough"]
    assert tag("Detect") == "Detect"


# ---------------------------------------------------------------------------------------------
# built trees tick


def tick(tree: py_trees.trees.BehaviourTree) -> Status:
    tree.tick()
    return tree.root.status


def test_loop_ticks_with_recovery(library: TreeLibrary) -> None:
    tree = py_trees.trees.BehaviourTree(library.build("loop"))
    tree.setup()
    nodes = by_path(tree.root)
    recovery = nodes["loop/Repeat/Attempt/GraspOrRecover/Recovery"]
    assert isinstance(recovery, RecoveryNode) and recovery.number_of_retries == 1
    # attempt 1: Detect RUNNING, then SUCCESS → Grasp F → Recovery: Retry F, Backoff S, Retry S
    assert [tick(tree) for _ in range(2)] == [Status.RUNNING, Status.RUNNING]
    assert nodes["loop/Repeat/Attempt/GraspOrRecover/Recovery/Backoff"].ticks == 1
    # attempt 2 completes the Repeat
    assert [tick(tree) for _ in range(2)] == [Status.RUNNING, Status.SUCCESS]
    assert nodes["loop/Repeat/Attempt/Detect"].ticks == 4


def test_eternal_guard_reads_the_blackboard(library: TreeLibrary) -> None:
    writer = py_trees.blackboard.Client(name="test")
    writer.register_key("/target/valid", access=py_trees.common.Access.WRITE)
    tree = py_trees.trees.BehaviourTree(library.build("guarded"))
    assert tick(tree) == Status.FAILURE       # key unset: the comparison does not hold
    writer.set("/target/valid", True)
    assert tick(tree) == Status.RUNNING
    writer.set("/target/valid", False)
    assert tick(tree) == Status.FAILURE
    assert tree.root.decorated.status == Status.INVALID


def test_parallel_and_round_robin(library: TreeLibrary) -> None:
    parallel = py_trees.trees.BehaviourTree(library.build("parallel"))
    parallel.setup()
    assert tick(parallel) == Status.SUCCESS
    rotate = library.build("rotate")
    picked = []
    for _ in range(3):
        rotate.tick_once()
        picked.append(rotate.current_child.name)
    assert picked == ["Left", "Right", "Left"]


def test_timeout_from_yaml_runs_on_the_driver_clock(library: TreeLibrary) -> None:
    class Clock:
        t = 0.0

        def now(self) -> float:
            return self.t

    clock = Clock()
    tree = py_trees.trees.BehaviourTree(library.build("cycles", {"first": "RUNNING"}))
    tree.root.decorated.params["script"] = ["RUNNING"]
    tree.setup(drivers=type("Drivers", (), {"clock": clock})())
    assert tick(tree) == Status.RUNNING
    clock.t = 10.5
    assert tick(tree) == Status.FAILURE
