"""The built-in composites and decorators: py_trees' own, Nav2's Recovery/RoundRobin, and Subtree.

:func:`register_builtins` fills a :class:`~harvest_bt.tree.registry.Registry` (importing this module
registers nothing). Every spec carries its BehaviorTree.CPP v4 element name
for export (``NodeSpec.btcpp_tag``, or ``btcpp_tag_for(params)`` where it depends on ``memory``) and a
``validate`` hook for the rules a single :class:`ParamInfo` cannot express.

``Subtree`` is expanded by the loader (its child is the referenced tree's root, built as a
``py_trees.decorators.PassThrough``); it is registered so that listings and did-you-mean show it,
and its ``build`` refuses to be called directly.
"""

from __future__ import annotations

import operator
from collections.abc import Callable
from typing import Any

import py_trees
from py_trees.common import OneShotPolicy, ParallelPolicy, Status

from .controls import RecoveryNode, RoundRobin, Timeout
from .errors import did_you_mean
from .registry import SUBTREE, SUBTREE_PARAMS, NodeKind, NodeSpec, Registry
from .spec import ParamInfo

_MEMORY = ParamInfo(bool, description="resume at the RUNNING child (true) or re-tick from the first child (false)")
_OPERATORS: dict[str, Callable[[Any, Any], Any]] = {
    "==": operator.eq, "!=": operator.ne, "<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge,
}
_PARALLEL_POLICIES = ("success_on_all", "success_on_one", "success_on_selected")
_ONESHOT_POLICIES = {"on_completion": OneShotPolicy.ON_COMPLETION,
                     "on_successful_completion": OneShotPolicy.ON_SUCCESSFUL_COMPLETION}

_Build = Callable[[str, dict[str, Any], list[Any]], Any]


def _build_parallel(name: str, params: dict[str, Any], children: list[Any]) -> Any:
    policy: ParallelPolicy.Base
    if params["policy"] == "success_on_all":
        policy = ParallelPolicy.SuccessOnAll(synchronise=params["synchronise"])
    elif params["policy"] == "success_on_one":
        policy = ParallelPolicy.SuccessOnOne()
    else:
        selected = [next(c for c in children if c.name == n) for n in params["selected"]]
        policy = ParallelPolicy.SuccessOnSelected(children=selected, synchronise=params["synchronise"])
    return py_trees.composites.Parallel(name=name, policy=policy, children=children)


def _check_parallel(params: dict[str, Any], child_names: list[str]) -> list[tuple[str | None, str]]:
    policy, selected = params["policy"], params["selected"]
    if policy != "success_on_selected":
        problems: list[tuple[str | None, str]] = []
        if selected is not None:
            problems.append(("selected", "parameter 'selected' is only used with policy 'success_on_selected'"))
        if policy == "success_on_one" and params["synchronise"]:
            problems.append(("synchronise", "parameter 'synchronise' has no effect with policy 'success_on_one'"))
        return problems
    if selected is None:
        return [(None, "missing required parameter 'selected' (policy is 'success_on_selected')")]
    if not selected:
        return [("selected", "parameter 'selected' must name at least one child")]
    problems = []
    for n in selected:
        count = child_names.count(n)
        if count == 0:
            problems.append(("selected", f"selected child {n!r} is not a child of this Parallel"
                                         f"{did_you_mean(n, child_names)}"))
        elif count > 1:
            problems.append(("selected", f"selected child {n!r} is ambiguous: {count} children have that name"))
    return problems


def _check_timeout(params: dict[str, Any], child_names: list[str]) -> list[tuple[str | None, str]]:
    if params["duration"] <= 0:
        return [("duration", f"parameter 'duration' = {params['duration']!r} must be above 0")]
    return []


def _check_repeat(params: dict[str, Any], child_names: list[str]) -> list[tuple[str | None, str]]:
    if params["num_success"] == 0:
        return [("num_success", "parameter 'num_success' = 0 must be -1 (forever) or at least 1")]
    return []


def _check_guard(params: dict[str, Any], child_names: list[str]) -> list[tuple[str | None, str]]:
    if not params["key"].startswith("/"):
        return [("key", f"parameter 'key' = {params['key']!r} must be an absolute blackboard key (starting with '/')")]
    return []


def _build_guard(name: str, params: dict[str, Any], children: list[Any]) -> Any:
    key, compare, expected = params["key"], _OPERATORS[params["operator"]], params["value"]

    def condition(blackboard: py_trees.blackboard.Client) -> bool:
        """The comparison holds; an unset key or incomparable values do not."""
        try:
            return bool(compare(blackboard.get(key), expected))
        except (KeyError, TypeError, ValueError):
            return False

    return py_trees.decorators.EternalGuard(name=name, child=children[0], condition=condition, blackboard_keys=[key])


def _build_subtree(name: str, params: dict[str, Any], children: list[Any]) -> Any:
    raise RuntimeError("Subtree nodes are expanded by the tree loader (TreeLibrary.build), not built directly")


def _plain_decorator(cls: type) -> _Build:
    return lambda name, params, children: cls(name=name, child=children[0])


def _memory_tag(with_memory: str, without: str) -> Callable[[dict[str, Any]], str]:
    return lambda params: with_memory if params["memory"] else without


def _composites() -> list[NodeSpec]:
    composite = {"kind": NodeKind.COMPOSITE, "min_children": 1, "max_children": None}
    return [
        NodeSpec("Sequence", build=lambda n, p, c: py_trees.composites.Sequence(n, memory=p["memory"], children=c),
                 params_spec={"memory": _MEMORY}, doc="tick children in order until one fails or runs",
                 btcpp_tag_for=_memory_tag("Sequence", "ReactiveSequence"), **composite),
        NodeSpec("Selector", build=lambda n, p, c: py_trees.composites.Selector(n, memory=p["memory"], children=c),
                 params_spec={"memory": _MEMORY}, doc="tick children in priority order until one succeeds or runs",
                 btcpp_tag_for=_memory_tag("Fallback", "ReactiveFallback"), **composite),
        NodeSpec("Parallel", build=_build_parallel, validate=_check_parallel, btcpp_tag="Parallel",
                 doc="tick every child every tick; the policy decides success", params_spec={
                     "policy": ParamInfo(str, choices=_PARALLEL_POLICIES, description="when the parallel succeeds"),
                     "synchronise": ParamInfo(bool, default_value=False,
                                              description="skip children that already succeeded"),
                     "selected": ParamInfo(list[str], required=False,
                                           description="child names that must succeed (success_on_selected)"),
                 }, **composite),
        NodeSpec("Recovery", build=lambda n, p, c: RecoveryNode(n, c, number_of_retries=p["number_of_retries"]),
                 kind=NodeKind.COMPOSITE, min_children=2, max_children=2, btcpp_tag="RecoveryNode",
                 doc="run child 0; on failure run the recovery (child 1) and retry",
                 params_spec={"number_of_retries": ParamInfo(int, default_value=1, minimum=0,
                                                             description="recoveries before giving up")}),
        NodeSpec("RoundRobin", build=lambda n, p, c: RoundRobin(n, c), btcpp_tag="RoundRobin",
                 doc="try children in turn, resuming after the last one that succeeded", **composite),
    ]


def _decorators() -> list[NodeSpec]:
    decorator = {"kind": NodeKind.DECORATOR, "min_children": 1, "max_children": 1}
    d = py_trees.decorators
    specs = [
        NodeSpec("Retry", build=lambda n, p, c: d.Retry(n, c[0], num_failures=p["num_failures"]),
                 btcpp_tag="RetryUntilSuccessful",
                 doc="re-run the child until it succeeds, up to num_failures failures",
                 params_spec={"num_failures": ParamInfo(int, minimum=1, description="failures allowed")}, **decorator),
        NodeSpec("Timeout", build=lambda n, p, c: Timeout(n, c[0], duration=p["duration"]), btcpp_tag="Timeout",
                 validate=_check_timeout, doc="fail the child once it has run longer than duration (driver clock)",
                 params_spec={"duration": ParamInfo(float, description="budget in seconds")}, **decorator),
        NodeSpec("Repeat", build=lambda n, p, c: d.Repeat(n, c[0], num_success=p["num_success"]), btcpp_tag="Repeat",
                 validate=_check_repeat, doc="re-run the child until num_success successes; failure fails",
                 params_spec={"num_success": ParamInfo(int, minimum=-1,
                                                       description="successes to reach (-1: forever)")},
                 **decorator),
        NodeSpec("EternalGuard", build=_build_guard, validate=_check_guard,
                 doc="run the child while a blackboard comparison holds, FAILURE otherwise", params_spec={
                     "key": ParamInfo(str, description="absolute blackboard key"),
                     "operator": ParamInfo(str, choices=tuple(_OPERATORS), description="comparison"),
                     "value": ParamInfo((int, float, bool, str, type(None)), description="the value compared with"),
                 }, **decorator),
        NodeSpec("Condition", build=lambda n, p, c: d.Condition(n, c[0], status=Status[p["status"]]),
                 doc="RUNNING until the child returns status, then SUCCESS", params_spec={
                     "status": ParamInfo(str, default_value="SUCCESS", choices=("SUCCESS", "FAILURE", "RUNNING"),
                                         description="the child status waited for")}, **decorator),
        NodeSpec("OneShot", build=lambda n, p, c: d.OneShot(n, c[0], policy=_ONESHOT_POLICIES[p["policy"]]),
                 btcpp_tag="RunOnce", doc="run the child to completion once, then keep returning its result",
                 params_spec={"policy": ParamInfo(str, default_value="on_successful_completion",
                                                  choices=tuple(_ONESHOT_POLICIES),
                                                  description="which completion counts")}, **decorator),
        NodeSpec(SUBTREE, build=_build_subtree, params_spec=dict(SUBTREE_PARAMS), btcpp_tag="SubTree",
                 doc="another named tree, with parameter overrides (expanded by the loader)", **decorator),
    ]
    plain = {
        "Inverter": ("swap SUCCESS and FAILURE", "Inverter"),
        "SuccessIsFailure": ("turn SUCCESS into FAILURE", "ForceFailure"),
        "FailureIsSuccess": ("turn FAILURE into SUCCESS", "ForceSuccess"),
        "FailureIsRunning": ("turn FAILURE into RUNNING", None),
        "RunningIsFailure": ("turn RUNNING into FAILURE", None),
        "RunningIsSuccess": ("turn RUNNING into SUCCESS", None),
        "SuccessIsRunning": ("turn SUCCESS into RUNNING", "KeepRunningUntilFailure"),
        "PassThrough": ("return the child's status unchanged", None),
    }
    specs += [NodeSpec(name, build=_plain_decorator(getattr(d, name)), doc=doc, btcpp_tag=tag, **decorator)
              for name, (doc, tag) in plain.items()]
    return specs


def register_builtins(registry: Registry) -> None:
    """Register the built-in composites and decorators (and the Subtree entry) into ``registry``."""
    for spec in [*_composites(), *_decorators()]:
        registry.add(spec)
