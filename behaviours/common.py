"""Helpers shared by the built-in leaves: failing with a reason, reading the target state."""

from __future__ import annotations

import numpy as np
import py_trees

from harvest_bt import blackboard as bbk
from harvest_bt.tree.spec import HarvestBehaviour
from harvest_bt.types import TargetEstimate

Status = py_trees.common.Status

TARGET_KEYS = (bbk.P_HAT, bbk.MASK, bbk.MASK_POSE, bbk.VALID, bbk.CONFIDENCE, bbk.N_LOST, bbk.SOURCE_ID)


def fail(leaf: HarvestBehaviour, reason: str) -> Status:
    """Return FAILURE, recording ``reason`` as the attempt's failure reason and the leaf's feedback."""
    leaf.feedback_message = reason
    leaf.write(bbk.FAILURE_REASON, reason)
    leaf.logger.warning(reason)
    return Status.FAILURE


def read_target(leaf: HarvestBehaviour) -> TargetEstimate | None:
    """The held target from the blackboard, or None when no attempt has selected one."""
    P_hat = leaf.read(bbk.P_HAT)
    if P_hat is None:
        return None
    return TargetEstimate(P_hat=np.asarray(P_hat, float), mask=leaf.read(bbk.MASK),
                          valid=bool(leaf.read(bbk.VALID, False)), confidence=float(leaf.read(bbk.CONFIDENCE, 0.0)),
                          n_lost=int(leaf.read(bbk.N_LOST, 0)), source_id=leaf.read(bbk.SOURCE_ID),
                          mask_T_BC=leaf.read(bbk.MASK_POSE))


def write_target(leaf: HarvestBehaviour, est: TargetEstimate) -> None:
    """Publish a target estimate as the separate /target/* keys (so dumps show each)."""
    leaf.write(bbk.P_HAT, np.asarray(est.P_hat, float))
    leaf.write(bbk.MASK, est.mask)
    leaf.write(bbk.MASK_POSE, est.mask_T_BC)
    leaf.write(bbk.VALID, bool(est.valid))
    leaf.write(bbk.CONFIDENCE, float(est.confidence))
    leaf.write(bbk.N_LOST, int(est.n_lost))
    leaf.write(bbk.SOURCE_ID, est.source_id)
