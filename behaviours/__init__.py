"""The built-in leaves of harvest-bt (installed as ``harvest_bt.behaviours``).

Importing this package registers nothing: :func:`register` adds every leaf to a registry. It is this
package's own ``harvest_bt.leaves`` entry point (pyproject.toml), through which
:func:`harvest_bt.tree.plugins.default_registry` finds it, as it finds a third party's leaves.
"""

from __future__ import annotations

from harvest_bt.tree.registry import Registry

from . import episode, grasp, motion, perception, policy, scheduling, tracking

LEAF_MODULES = (episode, grasp, motion, perception, policy, scheduling, tracking)


def register(registry: Registry) -> None:
    """Register the built-in leaves (every ``@register_leaf`` class of :data:`LEAF_MODULES`)."""
    for module in LEAF_MODULES:
        registry.add_module(module, origin="harvest_bt")
