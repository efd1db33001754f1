"""The node registry: type name → how to build it and what it accepts.

Built-in composites and decorators are registered by :mod:`harvest_bt.tree.builtins`; built-in leaves
register themselves when :mod:`harvest_bt.behaviours` is imported (``@register_leaf``). A third-party
package adds leaves through the ``harvest_bt.leaves`` entry-point group, without editing this project::

    [project.entry-points."harvest_bt.leaves"]
    my_leaves = "my_pkg.leaves"              # a module: importing it runs its @register_leaf calls
    Spray = "my_pkg.leaves:SprayLeaf"         # a class: registered under the entry-point name
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from types import ModuleType
from typing import Any

from .spec import HarvestBehaviour, ParamInfo

ENTRY_POINT_GROUP = "harvest_bt.leaves"


class NodeKind(enum.Enum):
    """What a node type is, which fixes how many children it takes."""

    LEAF = "leaf"
    DECORATOR = "decorator"
    COMPOSITE = "composite"


@dataclass
class NodeSpec:
    """One registered node type.

    ``build(name, params, children)`` returns the py_trees behaviour; ``params`` have been validated
    against ``params_spec`` and resolved. ``min_children``/``max_children`` bound the child count
    (``None`` = unbounded). ``btcpp_tag`` is the BehaviorTree.CPP v4 element name used on export;
    ``btcpp_tag_for(params)``, when set, picks it from the resolved params instead (a Sequence with
    memory is ``Sequence``, since py_trees restarts a memory sequence after a failure as BT.CPP's
    Sequence does; without memory it is ``ReactiveSequence``); :meth:`btcpp_tag_of` applies the rule. ``validate(params, child_names)``, when set, checks what ``params_spec`` cannot express
    (cross-parameter rules, names of children) and returns ``(parameter or None, message)`` problems,
    reported by the loader at that parameter's value or at the node.
    """

    name: str
    kind: NodeKind
    build: Callable[[str, dict[str, Any], list[Any]], Any]
    params_spec: dict[str, ParamInfo] = field(default_factory=dict)
    min_children: int = 0
    max_children: int | None = 0
    doc: str = ""
    btcpp_tag: str | None = None
    leaf_class: type | None = None
    origin: str = "harvest_bt"
    btcpp_tag_for: Callable[[dict[str, Any]], str] | None = None
    validate: Callable[[dict[str, Any], list[str]], list[tuple[str | None, str]]] | None = None

    def btcpp_tag_of(self, params: dict[str, Any]) -> str:
        """The BehaviorTree.CPP v4 element name of a node of this type with these resolved params."""
        if self.btcpp_tag_for is not None:
            return self.btcpp_tag_for(params)
        return self.btcpp_tag or self.name


class Registry:
    """Maps node type names to :class:`NodeSpec`."""

    def __init__(self) -> None:
        self._specs: dict[str, NodeSpec] = {}

    def add(self, spec: NodeSpec) -> None:
        """Register ``spec``; a second registration under the same name is an error."""
        existing = self._specs.get(spec.name)
        if existing is not None and existing.build is not spec.build and existing.leaf_class is not spec.leaf_class:
            raise ValueError(
                f"node type {spec.name!r} is already registered (by {existing.origin}); "
                f"{spec.origin} cannot register it again"
            )
        self._specs[spec.name] = spec

    def add_leaf(self, name: str, cls: type, origin: str = "harvest_bt") -> None:
        """Register a leaf class under ``name``; its PARAMS declare what YAML may set."""
        if not (isinstance(cls, type) and issubclass(cls, HarvestBehaviour)):
            raise TypeError(f"leaf {name!r}: {cls!r} is not a HarvestBehaviour subclass")

        def build(node_name: str, params: dict[str, Any], children: list[Any]) -> Any:
            return cls(name=node_name, **params)

        doc = (cls.__doc__ or "").strip().split("\n\n")[0].replace("\n", " ")
        self.add(NodeSpec(name=name, kind=NodeKind.LEAF, build=build, params_spec=dict(cls.PARAMS),
                          doc=doc, leaf_class=cls, origin=origin))

    def get(self, name: str) -> NodeSpec | None:
        """The spec registered under ``name``, or None."""
        return self._specs.get(name)

    def names(self) -> list[str]:
        """All registered type names, sorted."""
        return sorted(self._specs)

    def specs(self) -> list[NodeSpec]:
        """All specs, sorted by name."""
        return [self._specs[n] for n in self.names()]


REGISTRY = Registry()


def register_leaf(name: str | None = None) -> Callable[[type], type]:
    """Class decorator: register a leaf in the global registry under ``name`` (default: class name)."""

    def wrap(cls: type) -> type:
        REGISTRY.add_leaf(name or cls.__name__, cls, origin=cls.__module__)
        return cls

    return wrap


class PluginError(RuntimeError):
    """A ``harvest_bt.leaves`` entry point that cannot be loaded; the message names it in one line."""


def load_entry_points(registry: Registry) -> list[str]:
    """Register the leaves of every installed ``harvest_bt.leaves`` entry point; returns their names."""
    loaded = []
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        try:
            obj = ep.load()
            if isinstance(obj, type):
                registry.add_leaf(ep.name, obj, origin=ep.value)
            elif not isinstance(obj, ModuleType):
                raise TypeError("expected a module or a HarvestBehaviour class")
        except Exception as exc:
            raise PluginError(f"entry point '{ep.name} = {ep.value}' ({ENTRY_POINT_GROUP}): "
                              f"{type(exc).__name__}: {exc}") from exc
        loaded.append(ep.name)
    return loaded


_loaded = False


def default_registry() -> Registry:
    """The global registry with built-ins and every installed ``harvest_bt.leaves`` entry point loaded."""
    global _loaded
    if not _loaded:
        _loaded = True
        from . import builtins  # noqa: F401  (registers composites and decorators)
        import harvest_bt.behaviours  # noqa: F401  (registers the built-in leaves)

        load_entry_points(REGISTRY)
    return REGISTRY
