"""How a node type declares itself: parameters, blackboard keys and the node metadata.

Parameters build on py_trees 2.6's port conventions: a parameter is a
:class:`py_trees.ports.PortInformation` (type, required, description, default) extended with an
admissible range or a set of choices, so the loader can validate a YAML value before anything runs.
Blackboard keys a leaf reads and writes are declared as ``PortInformation`` too, keyed by absolute
blackboard key (``/target/P_hat``), so ``harvest-bt list`` and the dumps can say who touches what.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import py_trees
from py_trees.ports import PortInformation


@dataclass(frozen=True)
class ParamInfo(PortInformation):
    """A static node parameter, set in YAML and validated at load time.

    ``minimum``/``maximum`` bound numeric values (inclusive); ``choices`` restricts a value to a set.
    ``required=True`` with no default means the YAML must set it. ``finite``: a float (alone or in a
    list) must be a number, not NaN or ±inf (YAML's ``.nan``, ``.inf``), unless a parameter says otherwise.
    """

    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[Any, ...] | None = None
    finite: bool = True


@dataclass
class NodeMeta:
    """What the loader knows about one built node; attached to every node as ``node.hbt``.

    ``path`` is the node path inside its tree (``harvest/Harvest/Attempt/Detect``), used in error
    messages, dumps and exports. ``subtree`` is the referenced tree name for a subtree node. ``spec``
    is the :class:`~harvest_bt.tree.registry.NodeSpec` the node was built from (its kind, declared
    parameters and BehaviorTree.CPP tag, for the views and the export).
    """

    type_name: str
    path: str
    params: dict[str, Any] = field(default_factory=dict)
    file: str = ""
    line: int = 0
    col: int = 0
    subtree: str | None = None
    spec: Any = field(default=None, repr=False, compare=False)


class HarvestBehaviour(py_trees.behaviour.Behaviour):
    """Base class of harvest-bt leaves.

    A leaf declares, as class attributes:

    - ``PARAMS``: ``{name: ParamInfo}``; the loader validates YAML values against it and passes the
      resolved values to ``__init__`` as keyword arguments.
    - ``READS`` / ``WRITES``: ``{blackboard_key: PortInformation}``; the base class registers them with
      a py_trees blackboard client, so the activity stream and the dumps attribute every access.
    - ``DRIVERS``: names of the drivers it uses (attributes of the ``drivers`` object passed to
      ``setup(drivers=...)``); fetched in :meth:`setup` and available as ``self.drivers``.
    - ``CONDITION``: true for a leaf that only checks (SUCCESS or FAILURE, never RUNNING, no effect on
      the world): a BehaviorTree.CPP ``Condition`` on export, otherwise an ``Action``.

    Concrete drivers are injected at ``setup``, never imported by a leaf.
    """

    PARAMS: ClassVar[dict[str, ParamInfo]] = {}
    READS: ClassVar[dict[str, PortInformation]] = {}
    WRITES: ClassVar[dict[str, PortInformation]] = {}
    DRIVERS: ClassVar[tuple[str, ...]] = ()
    CONDITION: ClassVar[bool] = False

    def __init__(self, name: str, **params: Any) -> None:
        super().__init__(name=name)
        unknown = set(params) - set(self.PARAMS)
        if unknown:
            raise TypeError(f"{type(self).__name__}: unknown parameter(s) {sorted(unknown)}")
        self.params: dict[str, Any] = {
            key: params.get(key, info.default_value) for key, info in self.PARAMS.items()
        }
        self.bb = self.attach_blackboard_client(name=name)
        for key in self.READS:
            self.bb.register_key(key=key, access=py_trees.common.Access.READ)
        for key in self.WRITES:
            self.bb.register_key(key=key, access=py_trees.common.Access.WRITE)
        self.drivers: Any = None

    def setup(self, **kwargs: Any) -> None:
        """Take the injected drivers (``setup(drivers=...)``) and check the ones this leaf needs."""
        drivers = kwargs.get("drivers")
        if self.DRIVERS:
            if drivers is None:
                raise RuntimeError(f"{self.name}: setup() needs drivers={self.DRIVERS}")
            missing = [d for d in self.DRIVERS if getattr(drivers, d, None) is None]
            if missing:
                raise RuntimeError(f"{self.name}: the driver profile provides no {', '.join(missing)}")
        self.drivers = drivers

    def read(self, key: str, default: Any = None) -> Any:
        """Read an absolute blackboard key declared in READS or WRITES; ``default`` if unset."""
        try:
            return self.bb.get(key)
        except KeyError:
            return default

    def write(self, key: str, value: Any) -> None:
        """Write an absolute blackboard key declared in WRITES."""
        self.bb.set(key, value, overwrite=True)
