"""The node registry: type name → how to build it and what it accepts.

A :class:`Registry` is filled by explicit calls only — importing a module registers nothing (as
BehaviorTree.CPP's factory registers its built-ins in one place). :func:`harvest_bt.tree.plugins.default_registry`
makes the registry runs use: the built-in composites and decorators
(:func:`harvest_bt.tree.builtins.register_builtins`), then every installed ``harvest_bt.leaves`` entry
point — this package's own leaves (``harvest_bt = "harvest_bt.behaviours:register"`` in pyproject.toml)
as well as a third party's, added without editing this project::

    [project.entry-points."harvest_bt.leaves"]
    my_leaves = "my_pkg.leaves"              # a module: its @register_leaf classes
    Spray = "my_pkg.leaves:SprayLeaf"         # a class: registered under the entry-point name
    more = "my_pkg.leaves:register"          # a function called with the registry

``@register_leaf`` only marks a class with its registered name; :meth:`Registry.add_module` registers
the marked classes of a module.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

from .spec import HarvestBehaviour, ParamInfo

#: The Subtree node: expanded by the loader (its child is the referenced tree's root), registered by
#: the built-ins so listings and did-you-mean show it.
SUBTREE = "Subtree"
SUBTREE_PARAMS: dict[str, ParamInfo] = {
    "tree": ParamInfo(str, description="name of the referenced tree"),
    "params": ParamInfo(dict, required=False, description="parameter overrides for the referenced tree"),
}
#: The class attribute :func:`register_leaf` sets: the name a leaf class registers under.
LEAF_NAME_ATTR = "HBT_LEAF_NAME"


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

    def add_module(self, module: ModuleType, origin: str | None = None) -> list[str]:
        """Register every ``@register_leaf`` class defined in ``module``; returns their names."""
        added = []
        for value in vars(module).values():
            if isinstance(value, type) and value.__module__ == module.__name__ and LEAF_NAME_ATTR in vars(value):
                name = vars(value)[LEAF_NAME_ATTR]
                self.add_leaf(name, value, origin=origin or module.__name__)
                added.append(name)
        return added

    def get(self, name: str) -> NodeSpec | None:
        """The spec registered under ``name``, or None."""
        return self._specs.get(name)

    def names(self) -> list[str]:
        """All registered type names, sorted."""
        return sorted(self._specs)

    def specs(self) -> list[NodeSpec]:
        """All specs, sorted by name."""
        return [self._specs[n] for n in self.names()]


def register_leaf(name: str | None = None) -> Callable[[type], type]:
    """Class decorator: mark a leaf class to register under ``name`` (default: its class name).

    Nothing is registered at import; :meth:`Registry.add_module` registers the marked classes of a
    module (an entry point naming the module does that)."""

    def mark(cls: type) -> type:
        setattr(cls, LEAF_NAME_ATTR, name or cls.__name__)
        return cls

    return mark
