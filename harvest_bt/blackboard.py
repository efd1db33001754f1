"""The blackboard schema: every key the built-in leaves share (docs/design.md §5).

Keys are absolute and namespaced by concern. Leaves declare the ones they read and write
(``READS``/``WRITES``), so the py_trees activity stream, ``ticks.jsonl`` and the replay page show who
touched what.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from py_trees.ports import PortInformation

from harvest_bt.types import RGBDFrame, TargetEstimate

FRAME = "/perception/frame"
DETECTIONS = "/perception/detections"
CANDIDATES = "/perception/candidates"

P_HAT = "/target/P_hat"
MASK = "/target/mask"
MASK_POSE = "/target/mask_T_BC"
VALID = "/target/valid"
CONFIDENCE = "/target/confidence"
N_LOST = "/target/n_lost"
SOURCE_ID = "/target/source_id"
PHI = "/target/phi"
P_SELECTED = "/target/P_selected"
T_START = "/target/t_start"

E_T = "/policy/e_t"
X_T = "/policy/x_t"
CHUNK = "/policy/chunk"

ATTEMPTS = "/episode/attempts"
ATTEMPT_INDEX = "/episode/attempt_index"
FAILURE_REASON = "/episode/failure_reason"
END_REASON = "/episode/end_reason"
ORDER = "/episode/order"

SCHEMA: dict[str, PortInformation] = {
    FRAME: PortInformation(RGBDFrame, description="last RGB-D frame, with T_BC at capture"),
    DETECTIONS: PortInformation(list, description="detections (M_i, u_i, c_i) of eq. (4)"),
    CANDIDATES: PortInformation(list, description="candidates after eq. (4)-(7): list[Candidate]"),
    P_HAT: PortInformation(np.ndarray, description="held harvest point P̂ in the base frame (m)"),
    MASK: PortInformation(np.ndarray, description="target mask M̂ of the last match"),
    MASK_POSE: PortInformation(np.ndarray, description="camera pose T_C^B of the frame M̂ was seen in"),
    VALID: PortInformation(bool, description="v_t: refreshed by a detection this cycle"),
    CONFIDENCE: PortInformation(float, description="ĉ_t: detection confidence, decayed by γ when held"),
    N_LOST: PortInformation(int, description="consecutive cycles without a match"),
    SOURCE_ID: PortInformation(Any, description="ground-truth id of the scheduled fruit (sim/mock), else None"),
    PHI: PortInformation(float, description="occlusion index φ of the scheduled fruit at selection"),
    P_SELECTED: PortInformation(np.ndarray, description="harvest point at selection (m)"),
    T_START: PortInformation(float, description="attempt start (clock s): start of detection"),
    E_T: PortInformation(np.ndarray, description="harvest-point state e_t (8), eq. (9)"),
    X_T: PortInformation(np.ndarray, description="end-effector state x_t (7)"),
    CHUNK: PortInformation(np.ndarray, description="H×7 action chunk of the last query"),
    ATTEMPTS: PortInformation(list, description="one record per finished attempt"),
    ATTEMPT_INDEX: PortInformation(int, description="number of attempts started"),
    FAILURE_REASON: PortInformation(Any, description="why the current attempt failed, None while it has not"),
    END_REASON: PortInformation(str, description="why the episode ended"),
    ORDER: PortInformation(list, description="fixed harvest order planned once (fixed-order variant)"),
}


def ports(*keys: str) -> dict[str, PortInformation]:
    """The schema entries of ``keys``, for a leaf's READS/WRITES declaration."""
    return {key: SCHEMA[key] for key in keys}




#: The keys a :class:`~harvest_bt.types.TargetEstimate` is published under, one per field, so the
#: dumps show each (:func:`write_target`, :func:`read_target`).
TARGET_KEYS = (P_HAT, MASK, MASK_POSE, VALID, CONFIDENCE, N_LOST, SOURCE_ID)


class Reader(Protocol):
    """Reads absolute blackboard keys (a leaf, or any reader with the same ``read``)."""

    def read(self, key: str, default: Any = None) -> Any: ...


class Writer(Protocol):
    """Writes absolute blackboard keys (a leaf)."""

    def write(self, key: str, value: Any) -> None: ...


def read_target(reader: Reader) -> TargetEstimate | None:
    """The held target from its :data:`TARGET_KEYS`, or None when no attempt has selected one."""
    P_hat = reader.read(P_HAT)
    if P_hat is None:
        return None
    return TargetEstimate(P_hat=np.asarray(P_hat, float), mask=reader.read(MASK),
                          valid=bool(reader.read(VALID, False)), confidence=float(reader.read(CONFIDENCE, 0.0)),
                          n_lost=int(reader.read(N_LOST, 0)), source_id=reader.read(SOURCE_ID),
                          mask_T_BC=reader.read(MASK_POSE))


def write_target(writer: Writer, est: TargetEstimate) -> None:
    """Publish a target estimate under :data:`TARGET_KEYS`."""
    writer.write(P_HAT, np.asarray(est.P_hat, float))
    writer.write(MASK, est.mask)
    writer.write(MASK_POSE, est.mask_T_BC)
    writer.write(VALID, bool(est.valid))
    writer.write(CONFIDENCE, float(est.confidence))
    writer.write(N_LOST, int(est.n_lost))
    writer.write(SOURCE_ID, est.source_id)
