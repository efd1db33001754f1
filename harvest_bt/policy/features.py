"""What a policy is given and returns, named as LeRobot names a checkpoint's features (docs/design.md §3, §8).

- ``observation.images.wrist`` (:data:`IMAGE_KEY`): the wrist camera's RGB at the policy's input
  resolution, :data:`DEFAULT_IMAGE_SHAPE` = 96×128 (H×W: the camera's 480×640 ÷ 5, the input of the
  CPU-sized ACT of :mod:`harvest_bt.learning.training.configuration_act`; a checkpoint says its own
  in its config), downscaled with ``cv2.INTER_AREA`` by :func:`downscale`. The demonstration recorder
  and the policy driver both downscale the camera's full-resolution colour frame with this one
  function, so training and deployment pixels are identical.
- ``observation.state`` (:data:`STATE_KEY`, 7): x_t = [x, y, z, rx, ry, rz, gripper].
- ``observation.environment_state`` (:data:`ENV_KEY`, 8): e_t of eq. (9).
- ``action`` (:data:`ACTION_KEY`, 7): [dx, dy, dz, drx, dry, drz, gripper].
- ``observation.images.masks`` (:data:`MASK_KEY`): the union of the fruit masks in the same view as
  a 3-channel image (:func:`mask_image`), downscaled like the RGB: the ACT + masks baseline's input.

The dataset these are recorded into (names of the vector components, rate, video) is
:mod:`harvest_bt.learning.collection.schema`.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

IMAGE_KEY = "observation.images.wrist"
MASK_KEY = "observation.images.masks"
STATE_KEY = "observation.state"
ENV_KEY = "observation.environment_state"
ACTION_KEY = "action"

#: (height, width) of the policy's image input (the camera gives 480×640; ÷ 5 for CPU training).
DEFAULT_IMAGE_SHAPE: tuple[int, int] = (96, 128)


def downscale(rgb: np.ndarray, shape: tuple[int, int] = DEFAULT_IMAGE_SHAPE) -> np.ndarray:
    """``rgb`` (uint8 H×W×3) resized to ``shape`` = (H, W) with area averaging (a copy when already so)."""
    import cv2

    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"expected an H×W×3 image, got shape {rgb.shape}")
    h, w = (int(v) for v in shape)
    if rgb.shape[:2] == (h, w):
        return np.ascontiguousarray(rgb, dtype=np.uint8).copy()
    interpolation = cv2.INTER_AREA if h <= rgb.shape[0] and w <= rgb.shape[1] else cv2.INTER_LINEAR
    return cv2.resize(np.ascontiguousarray(rgb, dtype=np.uint8), (w, h), interpolation=interpolation)


def mask_image(masks: Iterable[np.ndarray], frame_shape: tuple[int, int]) -> np.ndarray:
    """The union of the fruit ``masks`` (boolean H×W each, the camera's resolution ``frame_shape``) as
    a uint8 H×W×3 image: 255 on any fruit, 0 elsewhere (all zeros when there is no mask)."""
    h, w = (int(v) for v in frame_shape)
    union = np.zeros((h, w), dtype=bool)
    for m in masks:
        m = np.asarray(m, dtype=bool)
        if m.shape != (h, w):
            raise ValueError(f"a fruit mask of shape {m.shape} in a {h}×{w} frame")
        union |= m
    return np.repeat((union.astype(np.uint8) * 255)[..., None], 3, axis=2)
