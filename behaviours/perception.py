"""Perception leaves: Detect (eq. 4) and BuildCandidates (eq. 4–7)."""

from __future__ import annotations

import numpy as np

from harvest_bt import blackboard as bbk
from harvest_bt.interfaces import FrameError
from harvest_bt.method.candidates import build_candidates
from harvest_bt.method.params import PERCEPTION
from harvest_bt.tree.registry import register_leaf
from harvest_bt.tree.spec import HarvestBehaviour, ParamInfo

from .common import Status, fail


@register_leaf()
class Detect(HarvestBehaviour):
    """Capture an RGB-D frame, stamp it with the camera pose T_C^B (eq. 6) and run the detector (eq. 4).

    FAILURE when the camera loses the frame or the detector cannot use it
    (:class:`~harvest_bt.interfaces.FrameError`: a frame of the wrong shape or dtype).
    """

    WRITES = bbk.ports(bbk.FRAME, bbk.DETECTIONS, bbk.FAILURE_REASON)
    DRIVERS = ("camera", "detector", "motion")

    lost_in_a_row = 0  # frames lost since the last one that arrived (the end reason says how many)

    def update(self) -> Status:
        frame = self.drivers.camera.capture()
        if frame is None:
            self.lost_in_a_row += 1
            return fail(self, f"lost frame: the camera returned no image ({self.lost_in_a_row} in a row)")
        self.lost_in_a_row = 0
        frame.T_BC = np.asarray(self.drivers.motion.camera_pose(), float)
        try:
            detections = self.drivers.detector.detect(frame)
        except FrameError as err:
            return fail(self, f"bad frame: {err}")
        self.write(bbk.FRAME, frame)
        self.write(bbk.DETECTIONS, list(detections))
        self.feedback_message = f"{len(detections)} detections"
        return Status.SUCCESS


@register_leaf()
class BuildCandidates(HarvestBehaviour):
    """Form the candidate set: confidence floor, depth check and EDT search (eq. 5), back-projection
    to the base frame (eq. 6) and the occlusion index (eq. 7). Succeeds with an empty set too. The
    defaults are :data:`harvest_bt.method.params.PERCEPTION`'s."""

    PARAMS = {
        "c_min": ParamInfo(float, required=False, default_value=PERCEPTION.c_min, minimum=0.0, maximum=1.0,
                           description="detection confidence floor c_min"),
        "tau_z": ParamInfo(float, required=False, default_value=PERCEPTION.tau_z, minimum=0.0,
                           description="depth consistency threshold τ_z of eq. (5) (m)"),
        "window": ParamInfo(int, required=False, default_value=PERCEPTION.window, minimum=1,
                            description="side of the search window W of eq. (5) (px)"),
        "lambda_d": ParamInfo(float, required=False, default_value=PERCEPTION.lambda_d, minimum=0.0,
                              description="EDT weight λ_d of eq. (5) (per px)"),
        "lambda_z": ParamInfo(float, required=False, default_value=PERCEPTION.lambda_z, minimum=0.0,
                              description="depth weight λ_z of eq. (5) (per m)"),
        "delta": ParamInfo(float, required=False, default_value=PERCEPTION.delta, minimum=0.0,
                           description="occluder depth margin δ of eq. (7) (m)"),
        "r": ParamInfo(int, required=False, default_value=PERCEPTION.r, minimum=0,
                       description="boundary dilation r of eq. (7) (px)"),
    }
    READS = bbk.ports(bbk.FRAME, bbk.DETECTIONS)
    WRITES = bbk.ports(bbk.CANDIDATES)

    def update(self) -> Status:
        frame = self.read(bbk.FRAME)
        detections = self.read(bbk.DETECTIONS, [])
        candidates = build_candidates(frame, detections, frame.T_BC, **self.params)
        self.write(bbk.CANDIDATES, candidates)
        self.feedback_message = f"{len(candidates)} of {len(detections)} detections kept"
        return Status.SUCCESS
