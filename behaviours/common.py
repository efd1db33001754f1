"""Helpers shared by the built-in leaves: failing with a reason."""

from __future__ import annotations

import py_trees

from harvest_bt import blackboard as bbk
from harvest_bt.tree.spec import HarvestBehaviour

Status = py_trees.common.Status


def fail(leaf: HarvestBehaviour, reason: str) -> Status:
    """Return FAILURE, recording ``reason`` as the attempt's failure reason and the leaf's feedback."""
    leaf.feedback_message = reason
    leaf.write(bbk.FAILURE_REASON, reason)
    leaf.logger.warning(reason)
    return Status.FAILURE
