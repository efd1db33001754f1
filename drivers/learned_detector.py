"""The learned detector: eq. (4) from the trained Mask R-CNN with its harvest-point branch
(docs/design.md §12), as the Detector driver of any profile (sim, RealSense, a recording).

``checkpoint`` is a detector checkpoint (``shipped:NAME``, a folder, a train-detector run). The
network is loaded once per process and checkpoint, readied for inference
(:func:`~harvest_bt.detection.inference.for_inference`) and shared by every driver made from it
(the evaluation builds drivers per episode). A frame is checked before it reaches the network: an empty
image gives no detections; an image that is not H×W×3 uint8, one smaller than
:data:`MIN_SIDE` px, or depth whose shape is not the image's raises
:class:`~harvest_bt.interfaces.FrameError` naming the frame (the Detect leaf fails, as for a lost frame).
"""

from __future__ import annotations

import threading
from functools import lru_cache
from pathlib import Path

import numpy as np

from harvest_bt.detection.checkpoints import DEFAULT_DETECTOR, load_detector, resolve_detector
from harvest_bt.detection.inference import for_inference, predict
from harvest_bt.devices import resolve_device
from harvest_bt.interfaces import FrameError
from harvest_bt.types import Detection, RGBDFrame

#: the smallest image side the network is given (px)
MIN_SIDE = 32


@lru_cache(maxsize=4)
def _shared_model(folder: Path, mtime: float, device: str):
    model, config, meta = load_detector(folder)
    return for_inference(model.to(device), device), config, meta


def check_frame(frame: RGBDFrame) -> bool:
    """True when the frame holds an image to detect in, False for an empty one; FrameError (naming
    the frame by its stamp) when it cannot be used."""
    rgb = frame.rgb
    where = f"frame at t={frame.stamp:.3f} s"
    if not isinstance(rgb, np.ndarray):
        raise FrameError(f"{where}: the image is a {type(rgb).__name__}, not an array")
    if rgb.size == 0:
        return False
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise FrameError(f"{where}: the image has shape {rgb.shape}, the detector needs H×W×3")
    if rgb.dtype != np.uint8:
        raise FrameError(f"{where}: the image is {rgb.dtype}, the detector needs uint8")
    if min(rgb.shape[:2]) < MIN_SIDE:
        raise FrameError(f"{where}: the image is {rgb.shape[1]}×{rgb.shape[0]} px, smaller than {MIN_SIDE} px a side")
    depth = frame.depth
    if depth is not None and np.shape(depth) != rgb.shape[:2]:
        raise FrameError(f"{where}: depth {np.shape(depth)} does not match the image {rgb.shape[:2]}")
    return True


class LearnedDetector:
    """Detector driver over a trained checkpoint. ``mask_threshold``: soft-mask level kept as the
    instance mask; ``min_pixels``: smaller masks are dropped (no depth median comes of them);
    ``device``: where the network runs (:func:`~harvest_bt.devices.resolve_device`)."""

    def __init__(self, checkpoint: str = DEFAULT_DETECTOR, mask_threshold: float = 0.5,
                 min_pixels: int = 20, device: str | None = "auto") -> None:
        folder = resolve_detector(checkpoint)
        weights = folder / "model.safetensors"
        self.device = resolve_device(device)
        self.model, self.config, self.meta = _shared_model(folder, weights.stat().st_mtime, self.device)
        self.checkpoint = str(checkpoint)
        self.mask_threshold, self.min_pixels = float(mask_threshold), int(min_pixels)
        self._lock = threading.Lock()  # one shared network: one forward pass at a time

    @property
    def name(self) -> str:
        return f"learned ({self.checkpoint}, {self.config.backbone}, {self.device})"

    def detect(self, frame: RGBDFrame) -> list[Detection]:
        if not check_frame(frame):
            return []
        with self._lock:
            return predict(self.model, frame.rgb, self.mask_threshold, self.min_pixels)
