"""The demonstration dataset's schema, shared by recording and training (docs/design.md §3, §8).

One frame per executed policy action at the control rate f = 12 Hz (:data:`FPS`), the features
named by :mod:`harvest_bt.policy.features`:

- ``observation.images.wrist``: the wrist camera's RGB at the policy's input resolution,
  ``DEFAULT_IMAGE_SHAPE`` = 96×128 (H×W: the camera's 480×640 ÷ 5, the input of the CPU-sized ACT;
  ``collect(image_shape=...)`` records any other), downscaled with ``cv2.INTER_AREA`` by
  :func:`~harvest_bt.policy.features.downscale`. The recorder takes the camera's own
  full-resolution colour pass and downscales it with the same function the deployed policy applies
  to ``frame.rgb``, so training and deployment pixels are identical (a direct low-resolution render
  is aliased — MuJoCo renders this camera without MSAA for the segmentation pass — and differs by up
  to ~50 grey levels on edges). Stored as ``video`` (AV1 through PyAV's bundled libsvtav1, LeRobot's
  default encoder: it works here without system FFmpeg; decoding falls back from torchcodec to PyAV).
- ``observation.state`` (7): x_t = [x, y, z, rx, ry, rz, gripper] (p, rotation vector of R_BE in the
  base frame, gripper opening 0 closed … 1 open).
- ``observation.environment_state`` (8): e_t of eq. (9) = [dx, dy, dz, px, py, pz, valid, confidence]
  (P̂ − p, P̂, v, ĉ), in the base frame.
- ``action`` (7): [dx, dy, dz, drx, dry, drz, gripper] (Δp, Δr in the base frame, target opening).
- ``observation.images.masks`` (recorded with ``masks=True``, the default of ``harvest-bt collect``):
  the union of every detected fruit's mask in the same view, 255 inside a fruit and 0 elsewhere,
  replicated over three channels (LeRobot's ACT backbone takes 3-channel images) and downscaled
  with the same ``downscale`` (so edges are grey) — the input of the ACT + masks baseline
  (:func:`~harvest_bt.policy.features.mask_image`). Stored as video like the RGB.

Every vector is float32. :func:`DATASET_FEATURES` builds the LeRobot ``features`` dict.
"""

from __future__ import annotations

from typing import Any

from harvest_bt.policy.features import ACTION_KEY, DEFAULT_IMAGE_SHAPE, ENV_KEY, IMAGE_KEY, MASK_KEY, STATE_KEY

FPS = 12
TASK = "harvest the selected orange"
REPO_ID = "harvest-bt/demos"

STATE_NAMES = ["x", "y", "z", "rx", "ry", "rz", "gripper"]
ENV_NAMES = ["dx", "dy", "dz", "px", "py", "pz", "valid", "confidence"]
ACTION_NAMES = ["dx", "dy", "dz", "drx", "dry", "drz", "gripper"]

#: Store the wrist images as video (True) or as PNG frames embedded in the parquet files (False).
USE_VIDEOS = True


def DATASET_FEATURES(image_shape: tuple[int, int] = DEFAULT_IMAGE_SHAPE, use_videos: bool = USE_VIDEOS,  # noqa: N802
                     masks: bool = False) -> dict[str, dict[str, Any]]:
    """The LeRobot ``features`` dict of the demonstrations for images of ``image_shape`` = (H, W);
    ``masks`` adds the fruit-mask image (:data:`~harvest_bt.policy.features.MASK_KEY`)."""
    h, w = (int(v) for v in image_shape)
    if h <= 0 or w <= 0:
        raise ValueError(f"image_shape must be two positive ints (height, width), got {image_shape!r}")
    image = {"dtype": "video" if use_videos else "image", "shape": (h, w, 3), "names": ["height", "width", "channels"]}
    return {
        IMAGE_KEY: dict(image),
        **({MASK_KEY: dict(image)} if masks else {}),
        STATE_KEY: {"dtype": "float32", "shape": (len(STATE_NAMES),), "names": list(STATE_NAMES)},
        ENV_KEY: {"dtype": "float32", "shape": (len(ENV_NAMES),), "names": list(ENV_NAMES)},
        ACTION_KEY: {"dtype": "float32", "shape": (len(ACTION_NAMES),), "names": list(ACTION_NAMES)},
    }


def image_shape_of(features: dict[str, dict[str, Any]]) -> tuple[int, int]:
    """(H, W) of the wrist image in a features dict (e.g. a dataset's ``meta.features``)."""
    shape = tuple(features[IMAGE_KEY]["shape"])
    return int(shape[0]), int(shape[1])
