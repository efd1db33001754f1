"""The registry a run uses: built-ins, then every installed ``harvest_bt.leaves`` entry point.

This is the one place nodes get registered (:func:`default_registry`); nothing registers on import.
The shipped leaves come in through this package's own entry point (``harvest_bt =
"harvest_bt.behaviours:register"`` in pyproject.toml), exactly as a third party's do, so the core
never imports the leaf package. An entry point names a module (its ``@register_leaf`` classes), a
:class:`~harvest_bt.tree.spec.HarvestBehaviour` class (registered under the entry point's name) or a
function called with the registry.
"""

from __future__ import annotations

import inspect
from importlib.metadata import entry_points
from types import ModuleType

from .builtins import register_builtins
from .registry import Registry
from .spec import HarvestBehaviour

ENTRY_POINT_GROUP = "harvest_bt.leaves"


class PluginError(RuntimeError):
    """A ``harvest_bt.leaves`` entry point that cannot be loaded; the message names it in one line."""


def load_entry_points(registry: Registry) -> list[str]:
    """Register the leaves of every installed ``harvest_bt.leaves`` entry point; returns their names.

    The same entry point seen twice (one distribution on two paths of ``sys.path``) is loaded once."""
    loaded: list[str] = []
    seen: set[tuple[str, str]] = set()
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if (ep.name, ep.value) in seen:
            continue
        seen.add((ep.name, ep.value))
        try:
            obj = ep.load()
            if isinstance(obj, type) and issubclass(obj, HarvestBehaviour):
                registry.add_leaf(ep.name, obj, origin=ep.value)
            elif isinstance(obj, ModuleType):
                registry.add_module(obj, origin=ep.value)
            elif callable(obj) and not inspect.isclass(obj):
                obj(registry)
            else:
                raise TypeError("expected a module, a HarvestBehaviour class or a function taking the registry")
        except Exception as exc:
            raise PluginError(f"entry point '{ep.name} = {ep.value}' ({ENTRY_POINT_GROUP}): "
                              f"{type(exc).__name__}: {exc}") from exc
        loaded.append(ep.name)
    return loaded


def default_registry() -> Registry:
    """A new registry with the built-in composites and decorators and every installed leaf entry point."""
    registry = Registry()
    register_builtins(registry)
    load_entry_points(registry)
    return registry
