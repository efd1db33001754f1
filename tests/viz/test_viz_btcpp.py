"""BehaviorTree.CPP v4 export, read back with py_trees 2.6's own XML parser."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import py_trees
import pytest
from py_trees.behaviour import Behaviour
from py_trees.common import ParallelPolicy, Status
from py_trees.parsers.behaviour_tree_xml import parse_behaviour_tree_xml
from py_trees.ports import PortsMixin

from harvest_bt.tree.registry import NodeKind, NodeSpec, Registry
from harvest_bt.tree.spec import HarvestBehaviour, NodeMeta, ParamInfo
from harvest_bt.viz.btcpp import btcpp_tag, to_btcpp_xml
from harvest_bt.viz.paths import node_kind, node_subtree

C, D = py_trees.composites, py_trees.decorators


class Detect(HarvestBehaviour):
    """Detection leaf."""

    PARAMS = {"c_min": ParamInfo(data_type=float, required=False, description="confidence floor",
                                 default_value=0.5)}

    def update(self) -> Status:
        return Status.SUCCESS


class TrackTarget(HarvestBehaviour):
    """Target tracking leaf."""

    PARAMS = {
        "T_max": ParamInfo(data_type=int, required=False, description="misses before abort", default_value=5),
        "hold": ParamInfo(data_type=bool, required=False, description="hold on a miss", default_value=True),
    }

    def update(self) -> Status:
        return Status.RUNNING


class Schedule(HarvestBehaviour):
    """Scheduling leaf with a list parameter and a parameter without default."""

    PARAMS = {
        "weights": ParamInfo(data_type=list, required=False, description="w_o, w_d", default_value=[1.0, 0.5]),
        "policy": ParamInfo(data_type=str, required=True, description="ordering"),
    }

    def update(self) -> Status:
        return Status.SUCCESS


class RoundRobin(C.Selector):
    """A project composite that is not a BT.CPP built-in (exported under the registry's btcpp_tag)."""


def leaf(cls: type, name: str, path: str, **params: Any) -> Behaviour:
    node = cls(name, **params)
    node.hbt = NodeMeta(cls.__name__, path, dict(node.params))
    return node


def approach(path: str, t_max: int) -> Behaviour:
    """The body of the 'approach' subtree, with a nested 'watch' subtree."""
    watch_body = C.Parallel("Watch", policy=ParallelPolicy.SuccessOnAll(), children=[
        leaf(Detect, "Look", f"{path}/Cycles/Watch/Watch/Look"), py_trees.behaviours.Running("Spin")])
    watch = D.PassThrough("Watch", watch_body)
    watch.hbt = NodeMeta("Subtree", f"{path}/Cycles/Watch", {}, subtree="watch")
    cycles = C.Sequence("Cycles", memory=False, children=[
        leaf(Detect, "Detect", f"{path}/Cycles/Detect"),
        leaf(TrackTarget, "Track", f"{path}/Cycles/Track", T_max=t_max),
        watch,
    ])
    return D.Timeout("Budget", D.Retry("Again", cycles, num_failures=3), duration=10.0)


def subtree(name: str, path: str, t_max: int) -> Behaviour:
    node = D.PassThrough(name, approach(f"{path}/approach", t_max))
    node.hbt = NodeMeta("Subtree", path, {"T_max": t_max}, subtree="approach")
    return node


def build_tree() -> Behaviour:
    base = "harvest/Harvest/Attempt"
    recover = C.Sequence("Recover", memory=True, children=[
        py_trees.behaviours.Success("Retract"),
        subtree("Approach", f"{base}/GraspOrRecover/Recover/Approach", 5),  # identical to the first use
        D.Inverter("Not", py_trees.behaviours.Failure("Lost")),
    ])
    grasp = C.Selector("GraspOrRecover", memory=False, children=[
        subtree("Approach", f"{base}/GraspOrRecover/Approach", 5), recover])
    rr = RoundRobin("Rotate", memory=True, children=[
        subtree("Approach", f"{base}/Rotate/Approach", 2),  # different parameters
        D.FailureIsRunning("Wait", py_trees.behaviours.Running("Idle")),
        D.OneShot("Once", D.FailureIsSuccess("Try", py_trees.behaviours.Failure("Fail")),
                  policy=py_trees.common.OneShotPolicy.ON_COMPLETION),
    ])
    rr.hbt = NodeMeta("RoundRobin", f"{base}/Rotate", {"start": 1}, spec=ROUND_ROBIN)
    attempt = C.Sequence("Attempt", memory=True, children=[
        leaf(Detect, "Detect", f"{base}/Detect", c_min=0.7),
        leaf(Detect, "Detect", f"{base}/Detect#2"),
        leaf(Schedule, "Schedule.v2", f"{base}/Schedule.v2", policy="priority", weights=[2.0, 0.25]),
        grasp,
        rr,
        D.SuccessIsFailure("Stop", py_trees.behaviours.Success("Done")),
    ])
    return D.Repeat("Harvest", attempt, num_success=-1)


#: The project composite's spec as the loader would attach it (``hbt.spec``), so the tags below do not
#: depend on the loader's registry.
ROUND_ROBIN = NodeSpec(name="RoundRobin", kind=NodeKind.COMPOSITE, build=lambda n, p, c: None,
                       min_children=1, max_children=None, btcpp_tag="RoundRobin")


# Placeholders for tags py_trees' parser does not build itself; they accept any attribute.
class PlaceholderLeaf(PortsMixin, Behaviour, register=False):
    INPUT_PORTS: dict = {}
    OUTPUT_PORTS: dict = {}

    def __init__(self, name: str, behaviour_class_name: str | None = None, **kwargs: Any) -> None:
        super().__init__(name=name, behaviour_class_name=behaviour_class_name)
        self.attributes = kwargs

    def update(self) -> Status:
        return Status.SUCCESS


class PlaceholderComposite(PortsMixin, C.Composite, register=False):
    INPUT_PORTS: dict = {}
    OUTPUT_PORTS: dict = {}

    def __init__(self, name: str, children: list | None = None, behaviour_class_name: str | None = None,
                 **kwargs: Any) -> None:
        super().__init__(name=name, children=children, behaviour_class_name=behaviour_class_name)
        self.attributes = kwargs

    def tick(self) -> Iterator[Behaviour]:
        yield self


class PlaceholderDecorator(PortsMixin, D.Decorator, register=False):
    INPUT_PORTS: dict = {}
    OUTPUT_PORTS: dict = {}

    def __init__(self, name: str, child: Behaviour, behaviour_class_name: str | None = None,
                 **kwargs: Any) -> None:
        super().__init__(name=name, child=child, behaviour_class_name=behaviour_class_name)
        self.attributes = kwargs

    def update(self) -> Status:
        return self.decorated.status


NODE_REGISTRY = {
    **{tag: PlaceholderLeaf for tag in ("Detect", "TrackTarget", "Schedule", "AlwaysSuccess", "AlwaysFailure",
                                        "Running")},
    **{tag: PlaceholderComposite for tag in ("SequenceWithMemory", "ReactiveSequence", "ReactiveFallback",
                                             "RoundRobin", "RecoveryNode")},
    **{tag: PlaceholderDecorator for tag in ("RetryUntilSuccessful", "Timeout", "Repeat", "ForceSuccess",
                                             "ForceFailure", "RunOnce")},
}  # Fallback, Parallel, Inverter and FailureIsRunning are built by py_trees' parser itself


def shape(node: Behaviour, depth: int = 0) -> Iterator[tuple[int, str, int, str]]:
    """Pre-order (depth, kind, child count, name); a subtree node stands for its child, as in BT.CPP."""
    if node_subtree(node) is not None:
        yield from shape(node.children[0], depth)
        return
    yield depth, node_kind(node), len(node.children), node.name
    for child in node.children:
        yield from shape(child, depth + 1)


def test_btcpp_tag_mapping() -> None:
    child = py_trees.behaviours.Success("x")
    assert btcpp_tag(C.Sequence("s", memory=True)) == "Sequence"
    assert btcpp_tag(C.Sequence("s", memory=False)) == "ReactiveSequence"
    assert btcpp_tag(C.Selector("s", memory=True)) == "Fallback"
    assert btcpp_tag(C.Selector("s", memory=False)) == "ReactiveFallback"
    assert btcpp_tag(C.Parallel("p", policy=ParallelPolicy.SuccessOnOne())) == "Parallel"
    assert btcpp_tag(D.Retry("r", child, 2)) == "RetryUntilSuccessful"
    assert btcpp_tag(D.Timeout("t", child, 1.5)) == "Timeout"
    assert btcpp_tag(D.Repeat("r", child, 3)) == "Repeat"
    assert btcpp_tag(D.Inverter("i", child)) == "Inverter"
    assert btcpp_tag(D.FailureIsSuccess("f", child)) == "ForceSuccess"
    assert btcpp_tag(D.SuccessIsFailure("f", child)) == "ForceFailure"
    assert btcpp_tag(D.OneShot("o", child, py_trees.common.OneShotPolicy.ON_COMPLETION)) == "RunOnce"
    assert btcpp_tag(D.FailureIsRunning("f", child)) == "FailureIsRunning"
    rr = RoundRobin("rr", memory=True)
    rr.hbt = NodeMeta("RoundRobin", "t/rr", spec=ROUND_ROBIN)
    assert btcpp_tag(rr) == "RoundRobin"
    assert btcpp_tag(leaf(Detect, "d", "t/d")) == "Detect"
    assert btcpp_tag(child) == "AlwaysSuccess" and btcpp_tag(py_trees.behaviours.Failure("f")) == "AlwaysFailure"
    assert btcpp_tag(py_trees.behaviours.Running("r")) == "Running"


def test_export_structure_and_models(tmp_path: Path) -> None:
    xml = to_btcpp_xml(build_tree(), "harvest")
    doc = ET.fromstring(xml)  # well-formed
    assert doc.tag == "root" and doc.attrib == {"BTCPP_format": "4", "main_tree_to_execute": "harvest"}
    trees = {bt.attrib["ID"]: bt for bt in doc.findall("BehaviorTree")}
    assert set(trees) == {"harvest", "approach", "approach_2", "watch"}
    assert all(len(bt) == 1 for bt in trees.values())
    uses = [(e.attrib["ID"], e.attrib["name"]) for e in doc.iter("SubTree")]
    assert uses.count(("approach", "Approach")) == 2 and ("approach_2", "Approach") in uses
    assert [e.attrib["ID"] for e in trees["approach"].iter("SubTree")] == ["watch"]
    assert [e.attrib["ID"] for e in trees["approach_2"].iter("SubTree")] == ["watch"]  # same nested body

    main = trees["harvest"][0]
    assert main.tag == "Repeat" and main.attrib == {"name": "Harvest", "num_cycles": "-1"}
    attempt = main[0]
    assert attempt.tag == "Sequence"
    assert [(e.tag, e.attrib["name"]) for e in attempt][:3] == [("Detect", "Detect"), ("Detect", "Detect_2"),
                                                               ("Schedule", "Schedule_v2")]
    assert attempt[0].attrib["c_min"] == "0.7"
    assert attempt[2].attrib["weights"] == "[2.0,0.25]" and attempt[2].attrib["policy"] == "priority"
    assert attempt[3].tag == "ReactiveFallback" and attempt[4].tag == "RoundRobin"
    assert attempt[4].attrib == {"name": "Rotate", "start": "1"}
    assert [e.tag for e in attempt[3][1]] == ["AlwaysSuccess", "SubTree", "Inverter"]
    budget = trees["approach"][0]
    assert budget.tag == "Timeout" and budget.attrib["msec"] == "10000"
    assert budget[0].tag == "RetryUntilSuccessful" and budget[0].attrib["num_attempts"] == "3"
    assert budget[0][0].tag == "ReactiveSequence"
    track = budget[0][0][1]
    assert track.attrib == {"name": "Track", "T_max": "5", "hold": "true"}
    assert trees["approach_2"][0][0][0][1].attrib["T_max"] == "2"
    watch = trees["watch"][0]
    assert watch.tag == "Parallel" and watch.attrib == {"name": "Watch", "success_count": "-1", "failure_count": "1"}

    model = doc.find("TreeNodesModel")
    assert model is not None
    actions = {a.attrib["ID"]: a for a in model.findall("Action")}
    assert set(actions) == {"Detect", "TrackTarget", "Schedule", "Running"}  # AlwaysSuccess/Failure are built in
    ports = {p.attrib["name"]: p for p in actions["TrackTarget"].findall("input_port")}
    assert ports["T_max"].attrib == {"name": "T_max", "default": "5", "type": "int"}
    assert ports["T_max"].text == "misses before abort"
    assert ports["hold"].attrib["default"] == "true"
    schedule = {p.attrib["name"]: p.attrib for p in actions["Schedule"].findall("input_port")}
    assert schedule == {"weights": {"name": "weights", "default": "[1.0,0.5]"},
                        "policy": {"name": "policy", "type": "std::string"}}
    assert actions["Detect"].find("input_port").attrib == {"name": "c_min", "default": "0.5", "type": "double"}
    controls = {(c.tag, c.attrib["ID"]): [p.attrib["name"] for p in c] for c in model if c.tag != "Action"}
    assert controls == {("Control", "RoundRobin"): ["start"], ("Decorator", "FailureIsRunning"): []}


def test_py_trees_parser_reads_the_export_back(tmp_path: Path) -> None:
    original = build_tree()
    path = tmp_path / "harvest.xml"
    path.write_text(to_btcpp_xml(original, "harvest"), encoding="utf-8")
    parsed = parse_behaviour_tree_xml(str(path), node_registry=NODE_REGISTRY)

    expected = list(shape(original))
    got = [(d, kind, n, name.split(".")[-1]) for d, kind, n, name in shape(parsed)]
    assert [g[:3] for g in got] == [e[:3] for e in expected]
    for (_, _, _, want), (_, _, _, name) in zip(expected, got, strict=True):
        want = want.replace(".", "_")
        assert name == want or re.fullmatch(re.escape(want) + r"_\d+", name), (want, name)
    assert sum(1 for *_, name in got if name == "Detect_2") == 1

    names = [node.name for node in parsed.iterate()]
    assert len(names) == len(set(names))  # the parser's own check passed too
    tags = {node.name.split(".")[-1]: getattr(node, "behaviour_class_name", type(node).__name__)
            for node in parsed.iterate()}
    assert tags["Harvest"] == "Repeat" and tags["Attempt"] == "Sequence"
    assert tags["GraspOrRecover"] == "ReactiveFallback" and tags["Rotate"] == "RoundRobin"
    assert tags["Budget"] == "Timeout" and tags["Again"] == "RetryUntilSuccessful"
    assert tags["Once"] == "RunOnce" and tags["Try"] == "ForceSuccess" and tags["Stop"] == "ForceFailure"
    kinds = {node.name.split(".")[-1]: type(node) for node in parsed.iterate()}
    assert kinds["Watch"] is C.Parallel and kinds["Not"] is D.Inverter and kinds["Wait"] is D.FailureIsRunning
    detect = next(n for n in parsed.iterate() if n.name.endswith("Attempt.Detect"))
    assert detect.attributes == {"c_min": "0.7"}


def test_tags_and_ports_follow_the_loader_registry() -> None:
    builtins = pytest.importorskip("harvest_bt.tree.builtins")
    registry = Registry()
    builtins.register_builtins(registry)

    def build(type_name: str, name: str, params: dict[str, Any], children: list[Behaviour]) -> Behaviour:
        node = registry.get(type_name).build(name, params, children)
        node.hbt = NodeMeta(type_name, f"t/{name}", params, spec=registry.get(type_name))
        return node

    leaf_a, leaf_b = py_trees.behaviours.Success("a"), py_trees.behaviours.Running("b")
    recovery = build("Recovery", "Recover", {"number_of_retries": 2}, [leaf_a, leaf_b])
    timeout = build("Timeout", "Budget", {"duration": 2.5}, [recovery])
    fallback = build("Selector", "Choose", {"memory": True}, [timeout])
    root = build("Sequence", "Root", {"memory": False}, [fallback])
    doc = ET.fromstring(to_btcpp_xml(root, "t"))
    top = doc.find("BehaviorTree")[0]
    assert top.tag == "ReactiveSequence" and top[0].tag == "Fallback"
    assert top[0][0].tag == "Timeout" and top[0][0].attrib == {"name": "Budget", "msec": "2500"}
    assert top[0][0][0].attrib == {"name": "Recover", "number_of_retries": "2"}
    model = doc.find("TreeNodesModel")
    assert [p.attrib["name"] for p in model.find("Control[@ID='RecoveryNode']")] == ["number_of_retries"]


# -- the real BehaviorTree.CPP factory (C++, through the behaviortreepy bindings) ----------------------

SIMPLE_TREES = ("harvest", "harvest_fixed_order", "harvest_no_persistence", "look")


def _factory_with_models(bt: Any, xml: str) -> Any:
    """A BT.CPP factory with every TreeNodesModel entry registered under its category."""
    factory = bt.BehaviorTreeFactory()
    register = {"Action": factory.register_simple_action, "Condition": factory.register_simple_condition,
                "Decorator": factory.register_simple_decorator}
    for entry in ET.fromstring(xml).find("TreeNodesModel"):
        register[entry.tag](entry.get("ID"), lambda *args: bt.NodeStatus.SUCCESS)
    return factory


@pytest.mark.parametrize("tree", SIMPLE_TREES)
def test_the_shipped_trees_pass_btcpp_verify_xml(tree):
    """BT.CPP 4's own parser (VerifyXML: known node IDs, children per category, SubTree IDs) accepts the
    export. The trees with Nav2's RecoveryNode are left out: the bindings can register no Control node."""
    bt = pytest.importorskip("behaviortreepy", reason="behaviortreepy (BT.CPP bindings) is not installed")
    from harvest_bt.tree.loader import TreeLibrary
    from harvest_bt.tree.sources import default_tree_paths

    xml = to_btcpp_xml(TreeLibrary.load(default_tree_paths()).build(tree), tree)
    factory = _factory_with_models(bt, xml)
    factory.register_behavior_tree_from_text(xml)
    assert tree in factory.registered_behavior_trees()


def test_grasp_completed_is_a_condition_and_success_is_running_a_builtin():
    bt = pytest.importorskip("behaviortreepy", reason="behaviortreepy (BT.CPP bindings) is not installed")
    from harvest_bt.tree.loader import TreeLibrary
    from harvest_bt.tree.sources import default_tree_paths

    xml = to_btcpp_xml(TreeLibrary.load(default_tree_paths()).build("harvest"), "harvest")
    model = ET.fromstring(xml).find("TreeNodesModel")
    assert model.find("Condition[@ID='GraspCompleted']") is not None
    assert "<KeepRunningUntilFailure" in xml and "SuccessIsRunning" not in xml
    # a condition may hold no child: BT.CPP itself refuses the edited document
    broken = xml.replace('<GraspCompleted name="GraspCompleted" />',
                         '<GraspCompleted name="GraspCompleted"><AlwaysSuccess /></GraspCompleted>')
    with pytest.raises(Exception, match="must not have any child"):
        _factory_with_models(bt, broken).register_behavior_tree_from_text(broken)
