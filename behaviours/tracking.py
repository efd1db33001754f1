"""Target persistence leaves (Section III-F): TrackTarget (steps 1–3) and Reacquire (after a back-off)."""

from __future__ import annotations

import numpy as np

from harvest_bt import blackboard as bbk
from harvest_bt.method.params import PERSISTENCE
from harvest_bt.method.mask_transfer import transfer_mask
from harvest_bt.method.persistence import track_step, update_on_match
from harvest_bt.tree.registry import register_leaf
from harvest_bt.tree.spec import HarvestBehaviour, ParamInfo
from harvest_bt.types import TargetEstimate

from .common import Status, fail
from .params import TAU_P


@register_leaf()
class TrackTarget(HarvestBehaviour):
    """One cycle of persistence: match a candidate by eq. (10) and blend it in with α (step 1), or hold
    P̂ with v = 0 and ĉ ← γĉ (step 2). FAILURE once the miss lasts more than T_max cycles (step 3);
    ``T_max: 0`` aborts at the first miss (the no-persistence ablation). With ``compensate_motion`` the
    mask test of eq. (10) uses M̂ carried into the current view by the known camera motion."""

    PARAMS = {
        "alpha": ParamInfo(float, required=False, default_value=PERSISTENCE.alpha, minimum=0.0, maximum=1.0,
                           description="blend factor α of step 1"),
        "gamma": ParamInfo(float, required=False, default_value=PERSISTENCE.gamma, minimum=0.0, maximum=1.0,
                           description="confidence decay γ of step 2"),
        "tau_iou": ParamInfo(float, required=False, default_value=PERSISTENCE.tau_iou, minimum=0.0, maximum=1.0,
                             description="mask overlap threshold τ_iou of eq. (10)"),
        "tau_p": TAU_P,
        "T_max": ParamInfo(int, required=False, default_value=PERSISTENCE.T_max, minimum=0,
                           description="misses tolerated before the attempt is aborted (cycles)"),
        "compensate_motion": ParamInfo(bool, required=False, default_value=True,
                                       description="carry M̂ into the current view with the camera motion before eq. (10)"),
    }
    READS = bbk.ports(bbk.CANDIDATES, bbk.FRAME, *bbk.TARGET_KEYS)
    WRITES = bbk.ports(*bbk.TARGET_KEYS, bbk.FAILURE_REASON)

    def update(self) -> Status:
        est = bbk.read_target(self)
        if est is None:
            return fail(self, "no target selected")
        params = dict(self.params)
        reference = self._reference_mask(est) if params.pop("compensate_motion") else None
        new, matched, abort = track_step(est, self.read(bbk.CANDIDATES, []), reference_mask=reference, **params)
        bbk.write_target(self, new)
        if abort:
            return fail(self, f"target lost: {new.n_lost} misses > T_max = {self.params['T_max']}")
        self.feedback_message = "matched" if matched is not None else f"held ({new.n_lost} misses, ĉ={new.confidence:.2f})"
        return Status.SUCCESS

    def _reference_mask(self, est: TargetEstimate) -> np.ndarray | None:
        """M̂ moved into the current frame's view, when both camera poses are known."""
        frame = self.read(bbk.FRAME)
        if frame is None or frame.T_BC is None or est.mask_T_BC is None or est.mask is None:
            return None
        return transfer_mask(est.mask, est.P_hat, est.mask_T_BC, frame.T_BC, frame.K)


@register_leaf()
class Reacquire(HarvestBehaviour):
    """Find the held target again after the camera moved (back-off, retry): the nearest candidate within
    ``tau_p`` of P̂ is matched (step 1, no mask overlap required, since the view changed); FAILURE if none."""

    PARAMS = {
        "alpha": TrackTarget.PARAMS["alpha"],
        "tau_p": ParamInfo(float, required=False, default_value=0.05, minimum=0.0,
                           description="distance within which a candidate is the held target (m)"),
    }
    READS = bbk.ports(bbk.CANDIDATES, *bbk.TARGET_KEYS)
    WRITES = bbk.ports(*bbk.TARGET_KEYS, bbk.FAILURE_REASON)

    def update(self) -> Status:
        est = bbk.read_target(self)
        if est is None:
            return fail(self, "no target selected")
        candidates = self.read(bbk.CANDIDATES, [])
        distances = [np.linalg.norm(c.P_B - est.P_hat) for c in candidates]
        if not distances or min(distances) >= self.params["tau_p"]:
            return fail(self, f"target not reacquired within {self.params['tau_p']} m")
        best = candidates[int(np.argmin(distances))]
        bbk.write_target(self, update_on_match(est, best, alpha=self.params["alpha"]))
        self.feedback_message = f"reacquired at {min(distances) * 100:.1f} cm"
        return Status.SUCCESS
