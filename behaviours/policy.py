"""QueryPolicy: form o_t = (RGB, x_t, e_t) (eq. 9) and get an H×7 chunk from the policy (eq. 1)."""

from __future__ import annotations

import numpy as np

from harvest_bt import blackboard as bbk
from harvest_bt.policy.features import mask_image
from harvest_bt.method.state import ee_state, harvest_point_state
from harvest_bt.tree.registry import register_leaf
from harvest_bt.tree.spec import HarvestBehaviour, ParamInfo

from .common import Status, fail


@register_leaf()
class QueryPolicy(HarvestBehaviour):
    """Query the policy on the current observation; FAILURE (the arm is not moved) if the chunk is
    malformed or holds NaN/inf, or has fewer than ``min_actions`` rows."""

    PARAMS = {
        "min_actions": ParamInfo(int, required=False, default_value=1, minimum=1,
                                 description="fewest actions an acceptable chunk may hold (set to k)"),
    }
    READS = bbk.ports(bbk.FRAME, bbk.DETECTIONS, *bbk.TARGET_KEYS)
    WRITES = bbk.ports(bbk.E_T, bbk.X_T, bbk.CHUNK, bbk.FAILURE_REASON)
    DRIVERS = ("policy", "motion", "gripper")

    def update(self) -> Status:
        est = bbk.read_target(self)
        frame = self.read(bbk.FRAME)
        if est is None or frame is None:
            return fail(self, "no target or frame to condition the policy on")
        T = self.drivers.motion.ee_pose()
        x_t = ee_state(T[:3, 3], T[:3, :3], self.drivers.gripper.opening())
        e_t = harvest_point_state(est.P_hat, T[:3, 3], est.valid, est.confidence)
        self.write(bbk.X_T, x_t)
        self.write(bbk.E_T, e_t)
        policy = self.drivers.policy
        if getattr(policy, "uses_masks", False):  # the ACT + masks baseline: every detected fruit's mask
            masks = mask_image([d.mask for d in self.read(bbk.DETECTIONS, None) or []], frame.rgb.shape[:2])
            chunk = policy.predict(frame.rgb, x_t, e_t, masks=masks)
        else:
            chunk = policy.predict(frame.rgb, x_t, e_t)
        chunk = np.asarray(chunk, dtype=float)
        if chunk.ndim != 2 or chunk.shape[1] != 7 or chunk.shape[0] < self.params["min_actions"]:
            return fail(self, f"policy returned a chunk of shape {chunk.shape}, expected (H≥{self.params['min_actions']}, 7)")
        if not np.all(np.isfinite(chunk)):
            return fail(self, "policy returned NaN/inf actions")
        self.write(bbk.CHUNK, chunk)
        return Status.SUCCESS
