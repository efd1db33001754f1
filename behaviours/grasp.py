"""GraspCompleted: the condition that ends an attempt's policy phase."""

from __future__ import annotations

from harvest_bt.tree.registry import register_leaf
from harvest_bt.tree.spec import HarvestBehaviour

from .common import Status


@register_leaf()
class GraspCompleted(HarvestBehaviour):
    """SUCCESS when the gripper is closed on a fruit (the gripper's holding signal), FAILURE otherwise."""

    DRIVERS = ("gripper",)
    CONDITION = True

    def update(self) -> Status:
        return Status.SUCCESS if self.drivers.gripper.is_holding() else Status.FAILURE
