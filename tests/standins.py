"""Stand-ins shared by the tests: small HarvestBehaviour leaves with declared parameters, no drivers,
for loading, validating and ticking trees without the shipped leaves; a gripper that only
remembers its openings, for the motion tests; and fp16 precisions with a CPU gradient scaler, for
the trainers' scaler checkpoints."""

from __future__ import annotations

from typing import Any

from py_trees.common import Status

from harvest_bt.tree.builtins import register_builtins
from harvest_bt.tree.registry import Registry
from harvest_bt.tree.spec import HarvestBehaviour, ParamInfo


class Detect(HarvestBehaviour):
    """Test stand-in for detection."""

    PARAMS = {"c_min": ParamInfo(float, default_value=0.5, minimum=0.0, maximum=1.0)}

    def update(self) -> Status:
        return Status.SUCCESS


class TrackTarget(HarvestBehaviour):
    """Test stand-in for target tracking (fails: the target is lost)."""

    PARAMS = {
        "T_max": ParamInfo(int, default_value=5, minimum=0),
        "alpha": ParamInfo(float, default_value=0.5, minimum=0.0, maximum=1.0),
        "tau_iou": ParamInfo(float, default_value=0.3, minimum=0.0, maximum=1.0),
    }

    def update(self) -> Status:
        return Status.FAILURE


class Execute(HarvestBehaviour):
    """Test stand-in for chunk execution."""

    def update(self) -> Status:
        return Status.SUCCESS


class Scripted(HarvestBehaviour):
    """Returns the statuses of ``script`` in turn, cycling; ``tag`` is any value, kept for the tests."""

    PARAMS = {"script": ParamInfo(list[str]), "tag": ParamInfo(Any, required=False)}

    def __init__(self, name: str, **params: Any) -> None:
        super().__init__(name, **params)
        self.ticks = 0

    def update(self) -> Status:
        script = self.params["script"]
        self.ticks += 1
        return Status[script[(self.ticks - 1) % len(script)]]


class Shaped(HarvestBehaviour):
    """A leaf with composite parameter types."""

    PARAMS = {
        "offset": ParamInfo(tuple[float, ...], required=False),
        "gain": ParamInfo((int, float), default_value=1),
        "mode": ParamInfo(str | None, required=False),
        "table": ParamInfo(dict, required=False),
    }

    def update(self) -> Status:
        return Status.SUCCESS


class Boom(HarvestBehaviour):
    """A leaf whose constructor fails, as one with a bad driver configuration would."""

    def __init__(self, name: str, **params: Any) -> None:
        raise RuntimeError("no camera configured")

    def update(self) -> Status:
        return Status.SUCCESS


def standin_registry(*leaves: type) -> Registry:
    """A registry with the built-in composites and decorators and the given stand-in leaves."""
    registry = Registry()
    register_builtins(registry)
    for cls in leaves:
        registry.add_leaf(cls.__name__, cls, origin=__name__)
    return registry


class FakeGripper:
    """A gripper that remembers its openings (``calls``) and never holds anything."""

    def __init__(self) -> None:
        self.g, self.calls = 1.0, []

    def set_opening(self, g: float) -> None:
        self.g = g
        self.calls.append(g)

    def opening(self) -> float:
        return self.g

    def is_holding(self) -> bool:
        return False

    def stop(self) -> None:
        pass


def cpu_fp16_precisions(monkeypatch, module) -> list:
    """Make ``module``'s trainer build every Precision as fp16 with a CPU GradScaler (and no autocast),
    so its scaler checkpointing can be tested without CUDA; returns the list of those it builds."""
    from harvest_bt.learning.training.precision import Precision

    made: list = []

    class CpuScaler(Precision):
        def __init__(self, amp: str, device: str) -> None:
            super().__init__("fp16", "cpu")
            self.dtype = None  # no autocast on the CPU: only the scaler is under test
            made.append(self)

    monkeypatch.setattr(module, "Precision", CpuScaler)
    return made
