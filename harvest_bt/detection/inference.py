"""Running the detector on one frame: eq. (4)'s {(M_i, u_i, c_i)} from an RGB image.

torchvision's Mask R-CNN returns, per instance, a box, a soft mask pasted into the frame, the
keypoint (continuous coordinates: pixel i spans [i, i+1)) and a score. A model whose
``keypoint_decode`` is "expectation" (:data:`~.model.KEYPOINT_DECODES`) has its keypoints decoded
again from the keypoint head's heatmaps by :func:`expected_keypoints`. :func:`to_detections` turns
that into :class:`~harvest_bt.types.Detection`\\ s: the mask thresholded at ``mask_threshold``, the
keypoint moved to the pixel-index convention of the method (pixel i centred at u = i), the score as
the confidence c_i, the box as it came (pixel edges). Masks smaller than ``min_pixels`` are dropped (no depth median can come of them).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from harvest_bt.types import Detection

#: torchvision's keypoints are continuous (pixel i spans [i, i+1)); the method's pixel i is centred at i
PIXEL_CENTRE = 0.5


def for_inference(model, device: str = "cpu"):
    """``model`` (eval mode) made faster to run and no longer trainable: every BatchNorm that follows
    a convolution is folded into it (its statistics and affine are constants once trained), and on
    the CPU the weights take the channels-last layout, which oneDNN's convolutions run without
    reordering every feature map (docs/design.md §12 gives the saving). The outputs are the same up
    to float rounding. Returns the model (changed in place); anything that is not a torch module is
    returned as it is."""
    import torch
    from torch import nn
    from torch.nn.utils.fusion import fuse_conv_bn_eval

    if not isinstance(model, nn.Module):
        return model
    model.eval()
    for module in model.modules():
        names = list(module._modules)
        for conv_name, norm_name in zip(names, names[1:]):
            conv, norm = module._modules[conv_name], module._modules[norm_name]
            if type(conv) is nn.Conv2d and type(norm) is nn.BatchNorm2d and norm.track_running_stats:
                module._modules[conv_name] = fuse_conv_bn_eval(conv, norm)
                module._modules[norm_name] = nn.Identity()
    if torch.device(device).type == "cpu":
        model.to(memory_format=torch.channels_last)
    return model


def image_tensor(rgb: np.ndarray):
    """uint8 H×W×3 → float32 3×H×W in [0, 1] (what the network takes)."""
    import torch

    return torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1).float().div_(255.0)


def expected_keypoints(heatmaps, boxes):
    """The softmax-weighted mean cell of each keypoint heatmap, in the boxes' continuous coordinates.

    ``heatmaps``: N×K×H×W logits over each box (cell (r, c) covers the box's [c, c+1)·w/W ×
    [r, r+1)·h/H); ``boxes``: N×4 (x1, y1, x2, y2). Returns N×K×3 (x, y, 1), torchvision's keypoint
    layout. Unlike the argmax it is sub-cell, and where the map has two modes it lands between them
    (docs/design.md §12).
    """
    import torch

    n, k, h, w = heatmaps.shape
    probs = torch.softmax(heatmaps.reshape(n, k, h * w).float(), dim=-1).reshape(n, k, h, w)
    cols = torch.arange(w, dtype=probs.dtype, device=probs.device)
    rows = torch.arange(h, dtype=probs.dtype, device=probs.device)
    mean_col = (probs.sum(dim=2) * cols).sum(dim=-1)
    mean_row = (probs.sum(dim=3) * rows).sum(dim=-1)
    boxes = boxes.to(probs.dtype)
    widths = (boxes[:, 2] - boxes[:, 0]).clamp(min=1)[:, None]
    heights = (boxes[:, 3] - boxes[:, 1]).clamp(min=1)[:, None]
    x = boxes[:, 0, None] + (mean_col + 0.5) * widths / w
    y = boxes[:, 1, None] + (mean_row + 0.5) * heights / h
    return torch.stack([x, y, torch.ones_like(x)], dim=-1)


def to_detections(output: dict[str, Any], mask_threshold: float = 0.5, min_pixels: int = 1) -> list[Detection]:
    """One image's torchvision output → detections, highest score first."""
    masks = (output["masks"][:, 0] >= mask_threshold).cpu().numpy()
    keypoints = output["keypoints"][:, 0, :2].cpu().numpy().astype(float) - PIXEL_CENTRE
    scores = output["scores"].cpu().numpy().astype(float)
    boxes = output["boxes"].cpu().numpy().astype(float)
    detections = []
    for mask, u, score, box in zip(masks, keypoints, scores, boxes):
        if np.count_nonzero(mask) < min_pixels or not np.all(np.isfinite(u)):
            continue
        detections.append(Detection(mask=mask, u=u, confidence=float(score), box=box))
    return detections


def predict(model, rgb: np.ndarray, mask_threshold: float = 0.5, min_pixels: int = 1) -> list[Detection]:
    """Run ``model`` (eval mode) on one uint8 RGB frame, on the device its weights are on."""
    import torch

    parameters = getattr(model, "parameters", None)
    first = next(iter(parameters()), None) if parameters is not None else None
    device = first.device if first is not None else "cpu"  # a stand-in model without weights: the CPU
    heatmaps: list = []
    predictor = getattr(getattr(model, "roi_heads", None), "keypoint_predictor", None)
    hook = None
    if getattr(model, "keypoint_decode", "argmax") == "expectation" and predictor is not None:
        hook = predictor.register_forward_hook(lambda _module, _inputs, out: heatmaps.append(out))
    try:
        with torch.inference_mode():
            output = model([image_tensor(rgb).to(device)])[0]
    finally:
        if hook is not None:
            hook.remove()
    if heatmaps and len(output["boxes"]) == len(heatmaps[-1]):
        # the heatmaps are over the detections' boxes, in order; decoding them over the boxes scaled
        # back to the frame equals decoding at the network's scale and scaling back (both are affine)
        output["keypoints"] = expected_keypoints(heatmaps[-1], output["boxes"])
    return to_detections(output, mask_threshold, min_pixels)
