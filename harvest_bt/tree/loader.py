"""Named behaviour trees from YAML: :class:`TreeLibrary`.

A library is loaded from tree files and directories (by default the shipped ``harvest_bt.trees``
plus ``HARVEST_BT_TREE_PATH``). Loading validates every tree completely — node types, parameters
against their :class:`~harvest_bt.tree.spec.ParamInfo`, child counts, ``$name`` references, Subtree
references with their overrides, cycles — by planning each tree exactly as :meth:`TreeLibrary.build`
would, without instantiating anything, and raises one :class:`TreeLoadError` listing every fault.
:meth:`TreeLibrary.build` then plans again (with the caller's overrides) and instantiates fresh
py_trees nodes through the registered ``NodeSpec.build`` callables, attaching a
:class:`~harvest_bt.tree.spec.NodeMeta` to each as ``node.hbt``.

The format is described in the project README; in short::

    include: [params.yaml]          # params files merged first (later wins), own params last
    params: {T_max: 5}              # referenced as "$T_max" in any parameter value
    trees:
      harvest:
        description: "..."
        root:
          Sequence:
            name: Attempt
            memory: true
            children:
              - Detect
              - TrackTarget: {T_max: $T_max}
              - Subtree: {tree: approach, params: {T_max: 0}}

``$name`` resolves in the override stack of the enclosing Subtree calls (innermost first), then in the
params scope of the file defining the tree being built.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import py_trees

from .errors import TreeError, TreeLoadError, did_you_mean
from .plugins import default_registry
from .registry import Registry

from .planner import Plan, Planner, tidy
from .sources import TreeDef, TreeSources, collect_trees, default_tree_paths, expand_paths




class TreeLibrary:
    """The named trees of a set of YAML files, validated; builds fresh py_trees trees by name."""

    def __init__(self, trees: dict[str, TreeDef], registry: Registry,
                 plans: dict[str, Plan] | None = None) -> None:
        self._trees = trees
        self.registry = registry
        self._plans = plans or {}  # each tree planned without overrides, as load() validated it

    @classmethod
    def load(cls, paths: Sequence[Path | str] | None = None, registry: Registry | None = None) -> TreeLibrary:
        """Load and fully validate the trees of ``paths`` (files and/or directories of ``*.yaml``).

        ``paths`` None → :func:`default_tree_paths`; ``registry`` None → the default registry.
        Raises :class:`TreeLoadError` with every fault found in any file or tree.
        """
        registry = default_registry() if registry is None else registry
        errors: list[TreeError] = []
        files = expand_paths(default_tree_paths() if paths is None else paths, errors)
        trees = collect_trees(files, TreeSources(errors), errors)
        planner = Planner(trees, registry, errors)
        plans = {name: planner.plan(tree, {}) for name, tree in trees.items()}
        if errors:
            raise TreeLoadError(tidy(errors))
        return cls(trees, registry, {name: plan for name, plan in plans.items() if plan is not None})

    def names(self) -> list[str]:
        """The tree names, sorted."""
        return sorted(self._trees)

    def file_of(self, name: str) -> Path:
        """The (resolved) file defining tree ``name``."""
        return self._tree(name).path

    def description(self, name: str) -> str:
        """The tree's ``description`` ("" if none)."""
        return self._tree(name).description

    def params_of(self, name: str) -> dict[str, Any]:
        """The params scope of the file defining tree ``name`` (includes merged), as a copy."""
        return copy.deepcopy(self._tree(name).scope)

    def build(self, name: str, overrides: dict[str, Any] | None = None) -> py_trees.behaviour.Behaviour:
        """A fresh py_trees tree for ``name``; ``overrides`` act like a Subtree call's ``params``.

        Every node gets ``node.hbt`` (:class:`NodeMeta`; ``file`` is the file name as given to
        :meth:`load`, as in error messages; ``params`` are the resolved values). Raises :class:`TreeLoadError` for an unknown
        tree or override name, a value an override makes invalid, or a node constructor that raises.
        """
        tree = self._tree(name)
        errors: list[TreeError] = []
        plan = Planner(self._trees, self.registry, errors).plan(tree, dict(overrides or {}))
        node = _materialise(plan, errors) if plan is not None else None
        if node is None:
            raise TreeLoadError(tidy(errors))
        return node

    def check_builds(self) -> None:
        """Run every node constructor that :meth:`build` would run for any tree without overrides.

        What ``harvest-bt validate`` checks beyond loading. A constructor's outcome depends only on
        its type, resolved parameters and children's names, so each distinct such node is
        constructed once (children stand in as named placeholders) and a fault is reported at every
        node that has it: a library of thousands of trees sharing subtrees validates in seconds.
        Raises :class:`TreeLoadError` listing every node whose constructor raises.
        """
        errors: list[TreeError] = []
        outcomes: dict[tuple[str, str, tuple[str, ...]], str | None] = {}
        stack = [self._plans[name] for name in reversed(self.names()) if name in self._plans]
        while stack:
            plan = stack.pop()
            stack.extend(reversed(plan.children))
            if plan.spec is None:  # a Subtree node: a PassThrough, nothing to check
                continue
            names = tuple(child.name for child in plan.children)
            key = (plan.meta.type_name, repr(plan.meta.params), names)
            if key not in outcomes:
                outcomes[key] = _constructor_fault(plan, names)
            if outcomes[key] is not None:
                meta = plan.meta
                errors.append(TreeError(meta.file, meta.line, meta.col, meta.path, outcomes[key]))
        if errors:
            raise TreeLoadError(tidy(errors))

    def _tree(self, name: str) -> TreeDef:
        tree = self._trees.get(name)
        if tree is None:
            raise TreeLoadError([TreeError("", 0, 0, "", f"unknown tree {name!r}{did_you_mean(name, self._trees)}")])
        return tree


def _constructor_fault(plan: Plan, child_names: tuple[str, ...]) -> str | None:
    """The message of the node's constructor fault, built with placeholder children (None: it builds)."""
    children = [py_trees.behaviours.Dummy(name=name) for name in child_names]
    try:
        plan.spec.build(plan.name, copy.deepcopy(plan.meta.params), children)
    except Exception as exc:  # noqa: BLE001 (any leaf constructor fault is reported at its node)
        return _cannot_build(plan.meta.type_name, exc)
    return None


def _cannot_build(type_name: str, exc: Exception) -> str:
    return f"cannot build {type_name}: {exc}"


def _materialise(plan: Plan, errors: list[TreeError]) -> py_trees.behaviour.Behaviour | None:
    """Instantiate a plan bottom-up; a constructor that raises becomes an error at its node."""
    children = [_materialise(child, errors) for child in plan.children]
    if any(child is None for child in children):
        return None
    meta = plan.meta
    try:
        if plan.spec is None:
            node = py_trees.decorators.PassThrough(name=plan.name, child=children[0])
        else:
            node = plan.spec.build(plan.name, copy.deepcopy(meta.params), children)
    except Exception as exc:  # noqa: BLE001 (any leaf constructor fault is reported at its node)
        errors.append(TreeError(meta.file, meta.line, meta.col, meta.path, _cannot_build(meta.type_name, exc)))
        return None
    node.hbt = meta
    return node
