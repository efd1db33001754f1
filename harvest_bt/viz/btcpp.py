"""Export a tree as BehaviorTree.CPP v4 XML, to open it in Groot2 or hand it to BT.CPP tooling.

The document has one ``<BehaviorTree>`` for the main tree and one per distinct subtree expansion:
a subtree node (``hbt.subtree``) becomes ``<SubTree ID=... name=.../>`` and its child the root of
that ``<BehaviorTree>``. Expansions with the same exported body share an ID (the subtree's name);
one that differs (other parameters) gets ``name_2``, ``name_3``, ... ``<TreeNodesModel>`` declares
every leaf type (a ``Condition`` when the leaf class says ``CONDITION``, else an ``Action``) and every
non-standard control node, with their parameters as input ports.

Tags come from the registry (``NodeSpec.btcpp_tag_of(params)``: a sequence with memory is
``Sequence``, which like py_trees' restarts after a failure; without memory ``ReactiveSequence``)
for loader-built nodes, from the py_trees class for plain ones, else the type name. A BT.CPP built-in gets its own ports (``msec``,
``num_attempts``, ...) computed from the instance; any other node exports its params as attributes.
Names are made unique among siblings (``_2``, ``_3``) and dots become ``_``, which
makes every name unique once py_trees' XML parser has expanded the subtrees and prefixed each name
with its ancestors' names joined by dots.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import Any

import py_trees
from py_trees.behaviour import Behaviour

from harvest_bt.tree.spec import ParamInfo

from .paths import declared_params, node_kind, node_params, node_subtree, node_type, param_text

C, D = py_trees.composites, py_trees.decorators

# BehaviorTree.CPP v4 built-in nodes: exported with their own ports, no TreeNodesModel entry needed.
BTCPP_BUILTINS = frozenset({
    "AlwaysSuccess", "AlwaysFailure",
    "Sequence", "SequenceWithMemory", "ReactiveSequence", "Fallback", "ReactiveFallback", "Parallel",
    "ParallelAll", "IfThenElse", "WhileDoElse", "Switch2", "Switch3", "Switch4", "Switch5", "Switch6",
    "Inverter", "ForceSuccess", "ForceFailure", "Repeat", "RetryUntilSuccessful", "KeepRunningUntilFailure",
    "Timeout", "Delay", "RunOnce", "Precondition", "SubTree",
})

PORT_TYPES = {bool: "bool", int: "int", float: "double", str: "std::string"}


def _parallel_ports(node: C.Parallel) -> dict[str, Any]:
    """BT.CPP Parallel thresholds equivalent to a py_trees parallel policy (any failure fails it)."""
    policy = node.policy
    if isinstance(policy, py_trees.common.ParallelPolicy.SuccessOnOne):
        success = 1
    elif isinstance(policy, py_trees.common.ParallelPolicy.SuccessOnSelected):
        success = len(policy.children)
    else:
        success = -1  # all children
    return {"success_count": success, "failure_count": 1}


# Tags of py_trees classes for nodes built without the loader (isinstance, first match wins).
_CLASS_TAGS: list[tuple[type, str]] = [
    (C.Parallel, "Parallel"), (D.Retry, "RetryUntilSuccessful"), (D.Timeout, "Timeout"), (D.Repeat, "Repeat"),
    (D.Inverter, "Inverter"), (D.FailureIsSuccess, "ForceSuccess"), (D.SuccessIsFailure, "ForceFailure"),
    (D.OneShot, "RunOnce"), (py_trees.behaviours.Success, "AlwaysSuccess"),
    (py_trees.behaviours.Failure, "AlwaysFailure"),
]


def _builtin_ports(node: Behaviour) -> dict[str, Any]:
    """The ports of a node exported as a BT.CPP built-in, read from the py_trees instance."""
    if isinstance(node, C.Parallel):
        return _parallel_ports(node)
    if isinstance(node, D.Retry):
        return {"num_attempts": node.num_failures}
    if isinstance(node, D.Timeout):
        return {"msec": round(node.duration * 1000)}
    if isinstance(node, D.Repeat):
        return {"num_cycles": node.num_success}
    if isinstance(node, D.OneShot):
        return {"then_skip": False}  # py_trees' OneShot keeps returning the child's final status
    return {}


def btcpp_tag(node: Behaviour) -> str:
    """The BT.CPP v4 element name for ``node``.

    A loader-built node gets ``NodeSpec.btcpp_tag_of(hbt.params)`` of the spec it was built from; a plain
    py_trees node maps from its class (a sequence or selector by its ``memory``); anything else is
    exported under its type name.
    """
    meta = getattr(node, "hbt", None)
    if meta is not None and (spec := meta.spec) is not None:
        return spec.btcpp_tag_of(meta.params)
    if isinstance(node, C.Sequence):
        return "Sequence" if node.memory else "ReactiveSequence"
    if isinstance(node, C.Selector):
        return "Fallback" if node.memory else "ReactiveFallback"
    return next((tag for cls, tag in _CLASS_TAGS if isinstance(node, cls)), node_type(node))


def _unique(base: str, taken: set[str]) -> str:
    """``base``, or ``base_2``, ``base_3``... whichever is not in ``taken``; recorded as taken."""
    name, k = base, 2
    while name in taken:
        name, k = f"{base}_{k}", k + 1
    taken.add(name)
    return name


class _Exporter:
    """Builds the document: bodies per subtree variant and the node models, while walking the tree."""

    def __init__(self, main_tree_id: str) -> None:
        self.trees: dict[str, ET.Element] = {}
        self.variants: dict[str, list[tuple[str, str]]] = {}
        self.ids = {main_tree_id}
        self.models: dict[str, tuple[str, dict[str, ParamInfo], set[str]]] = {}

    def element(self, node: Behaviour, taken: set[str]) -> ET.Element:
        """The element for ``node`` (named uniquely among ``taken`` sibling names) and its descendants."""
        name = _unique(node.name.replace(".", "_"), taken)
        subtree = node_subtree(node)
        if subtree is not None and len(node.children) == 1:
            return ET.Element("SubTree", {"ID": self.subtree_id(subtree, node.children[0]), "name": name})
        tag, ports = self.tag_and_ports(node)
        elem = ET.Element(tag, {"name": name, **{k: param_text(v) for k, v in ports.items() if v is not None}})
        child_names: set[str] = set()
        for child in node.children:
            elem.append(self.element(child, child_names))
        return elem

    def tag_and_ports(self, node: Behaviour) -> tuple[str, dict[str, Any]]:
        """Tag and attribute values of ``node``; a non-standard type is noted for the TreeNodesModel."""
        tag = btcpp_tag(node)
        if tag in BTCPP_BUILTINS:
            return tag, _builtin_ports(node)
        params = node_params(node)
        category = {"leaf": "Action", "decorator": "Decorator", "composite": "Control"}[node_kind(node)]
        if category == "Action" and getattr(node, "CONDITION", False):
            category = "Condition"
        self.models.setdefault(tag, (category, declared_params(node), set()))[2].update(params)
        return tag, params

    def subtree_id(self, subtree: str, body_root: Behaviour) -> str:
        """The ID of the ``<BehaviorTree>`` holding this expansion: reused if an identical one exists."""
        body = ET.Element("BehaviorTree")
        body.append(self.element(body_root, set()))
        text = ET.tostring(body, encoding="unicode")
        known = self.variants.setdefault(subtree, [])
        for known_text, known_id in known:
            if known_text == text:
                return known_id
        tree_id = _unique(subtree, self.ids)
        body.set("ID", tree_id)
        self.trees[tree_id] = body
        known.append((text, tree_id))
        return tree_id

    def nodes_model(self) -> ET.Element:
        """``<TreeNodesModel>``: every non-built-in type, its declared and used parameters as input ports."""
        model = ET.Element("TreeNodesModel")
        order = {"Action": 0, "Condition": 1, "Control": 2, "Decorator": 3}
        for tag, (category, declared, used) in sorted(self.models.items(), key=lambda i: (order[i[1][0]], i[0])):
            entry = ET.SubElement(model, category, {"ID": tag})
            for name, info in declared.items():
                attrs = {"name": name}
                if info.default_value is not None:
                    attrs["default"] = param_text(info.default_value)
                if info.data_type in PORT_TYPES:
                    attrs["type"] = PORT_TYPES[info.data_type]
                ET.SubElement(entry, "input_port", attrs).text = info.description or None
            for name in sorted(used - set(declared)):
                ET.SubElement(entry, "input_port", {"name": name})
        return model


def to_btcpp_xml(root: Behaviour, main_tree_id: str) -> str:
    """The tree under ``root`` as a BehaviorTree.CPP v4 XML document (``BTCPP_format="4"``)."""
    exporter = _Exporter(main_tree_id)
    main = ET.Element("BehaviorTree", {"ID": main_tree_id})
    main.append(exporter.element(root, set()))
    document = ET.Element("root", {"BTCPP_format": "4", "main_tree_to_execute": main_tree_id})
    document.append(main)
    document.extend(exporter.trees.values())
    document.append(exporter.nodes_model())
    ET.indent(document, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(document, encoding="unicode") + "\n"
