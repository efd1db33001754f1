"""Running the detector on one frame: eq. (4)'s {(M_i, u_i, c_i)} from an RGB image.

torchvision's Mask R-CNN returns, per instance, a box, a soft mask pasted into the frame, the
keypoint (continuous coordinates: pixel i spans [i, i+1)) and a score. :func:`to_detections` turns
that into :class:`~harvest_bt.types.Detection`\\ s: the mask thresholded at ``mask_threshold``, the
keypoint moved to the pixel-index convention of the method (pixel i centred at u = i), the score as
the confidence c_i. Masks smaller than ``min_pixels`` are dropped (no depth median can come of them).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from harvest_bt.types import Detection

#: torchvision's keypoints are continuous (pixel i spans [i, i+1)); the method's pixel i is centred at i
PIXEL_CENTRE = 0.5


def image_tensor(rgb: np.ndarray):
    """uint8 H×W×3 → float32 3×H×W in [0, 1] (what the network takes)."""
    import torch

    return torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1).float().div_(255.0)


def to_detections(output: dict[str, Any], mask_threshold: float = 0.5, min_pixels: int = 1) -> list[Detection]:
    """One image's torchvision output → detections, highest score first."""
    masks = (output["masks"][:, 0] >= mask_threshold).cpu().numpy()
    keypoints = output["keypoints"][:, 0, :2].cpu().numpy().astype(float) - PIXEL_CENTRE
    scores = output["scores"].cpu().numpy().astype(float)
    detections = []
    for mask, u, score in zip(masks, keypoints, scores):
        if np.count_nonzero(mask) < min_pixels or not np.all(np.isfinite(u)):
            continue
        detections.append(Detection(mask=mask, u=u, confidence=float(score)))
    return detections


def predict(model, rgb: np.ndarray, mask_threshold: float = 0.5, min_pixels: int = 1) -> list[Detection]:
    """Run ``model`` (eval mode) on one uint8 RGB frame, on the device its weights are on."""
    import torch

    parameters = getattr(model, "parameters", None)
    first = next(iter(parameters()), None) if parameters is not None else None
    device = first.device if first is not None else "cpu"  # a stand-in model without weights: the CPU
    with torch.inference_mode():
        output = model([image_tensor(rgb).to(device)])[0]
    return to_detections(output, mask_threshold, min_pixels)
