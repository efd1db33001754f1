"""Plain data types shared by the core, the leaves and the drivers (docs/design.md §3 frames and units).

SI units throughout. Pixels are ``(u, v)`` = (column, row), OpenCV convention. Masks are boolean
``H×W`` arrays; depth is float32 metres with 0 or NaN meaning "no depth".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


#: the lens distortion models harvest_bt.method.distortion undoes (librealsense's names)
DISTORTION_MODELS = ("none", "brown_conrady", "inverse_brown_conrady", "kannala_brandt4")


@dataclass(frozen=True)
class Distortion:
    """A camera's lens distortion: ``model`` (one of :data:`DISTORTION_MODELS`) and its five coefficients
    in librealsense's order; undone where eq. (6) back-projects (:mod:`harvest_bt.method.distortion`)."""

    model: str
    coeffs: tuple[float, ...]

    def __post_init__(self) -> None:
        if self.model not in DISTORTION_MODELS:
            raise ValueError(f"lens distortion model {self.model!r} cannot be undone for back-projection "
                             f"(supported: {', '.join(DISTORTION_MODELS)})")
        coeffs = np.asarray(self.coeffs, dtype=float)
        if coeffs.shape != (5,) or not np.all(np.isfinite(coeffs)):
            raise ValueError(f"lens distortion {self.model!r} needs 5 finite coefficients, got {list(self.coeffs)}")

    @property
    def is_zero(self) -> bool:
        """True when nothing needs undoing: no model, or a Brown–Conrady one with every coefficient 0 (a
        fisheye model is never the identity)."""
        return self.model == "none" or (self.model != "kannala_brandt4" and not any(self.coeffs))

    def describe(self) -> str:
        """For the log: the model and its coefficients."""
        return f"{self.model} {np.round(self.coeffs, 6).tolist()}"


@dataclass
class RGBDFrame:
    """One camera frame.

    ``rgb``: uint8 H×W×3. ``depth``: float32 H×W metres (0/NaN = no depth). ``K``: 3×3 intrinsics.
    ``stamp``: capture time in seconds (the driver clock). ``T_BC``: 4×4 camera pose in the base frame
    at capture (eq. 6: forward kinematics times the hand–eye calibration), filled by the Detect leaf.
    ``distortion``: the lens distortion of the image (None: none, as in the sim).
    """

    rgb: np.ndarray
    depth: np.ndarray
    K: np.ndarray
    stamp: float = 0.0
    T_BC: np.ndarray | None = None
    distortion: Distortion | None = None


@dataclass
class Detection:
    """One detection (M_i, u_i, c_i) of eq. (4).

    ``u`` is the predicted harvest point in pixels (u, v). ``source_id`` is the ground-truth fruit id
    when the detector knows it (sim ground truth, mocks); None for a learned detector. ``box``: the
    detector's own box (x0, y0, x1, y1, pixel edges) when it gives one (a learned detector's box
    branch: what box AP is measured on); None otherwise (the mask's extent stands for it).
    """

    mask: np.ndarray
    u: np.ndarray
    confidence: float
    source_id: int | None = None
    box: np.ndarray | None = None


@dataclass
class Candidate:
    """A detection that survived the confidence and depth checks (Section III-B/C).

    ``u_star``: the retained pixel of eq. (5). ``z_med``: median mask depth. ``P_C``/``P_B``: the
    back-projected harvest point in the camera and base frames, eq. (6). ``phi``: occlusion index,
    eq. (7). ``priority``: J(i) of eq. (8), filled by the scheduler. ``T_BC``: the camera pose of the
    frame it was seen in.
    """

    detection: Detection
    u_star: np.ndarray
    z_med: float
    P_C: np.ndarray
    P_B: np.ndarray
    phi: float = 0.0
    priority: float | None = None
    T_BC: np.ndarray | None = None

    @property
    def mask(self) -> np.ndarray:
        return self.detection.mask

    @property
    def confidence(self) -> float:
        return self.detection.confidence

    @property
    def source_id(self) -> int | None:
        return self.detection.source_id


@dataclass
class TargetEstimate:
    """The held target of Section III-F: P̂, M̂, v, ĉ and the miss counter n_lost.

    ``mask_T_BC`` is the camera pose of the frame M̂ was observed in, so M̂ can be carried into a
    later view of the moving eye-in-hand camera (:mod:`harvest_bt.method.mask_transfer`).
    """

    P_hat: np.ndarray
    mask: np.ndarray
    valid: bool
    confidence: float
    n_lost: int = 0
    source_id: int | None = None
    mask_T_BC: np.ndarray | None = None
