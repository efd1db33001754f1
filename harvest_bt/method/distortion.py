"""Lens distortion of a camera frame, undone where eq. (6) back-projects a pixel (docs/design.md §3).

A D405's colour stream is reported with a distortion model and five coefficients (librealsense's
``rs2_intrinsics.model`` and ``coeffs``), non-zero on that camera. The images are left as they are —
the detector was trained on such images, and eq. (5)'s pixel choice works in them — but the harvest
pixel u* is undistorted before eq. (6) lifts it: ``P_C = z · [x; y; 1]`` with (x, y) the undistorted
normalised coordinates instead of ``K⁻¹ [u; 1]``, with librealsense's meaning of each model
(``rs2_deproject_pixel_to_point``; the tests check against it).

The models (:data:`harvest_bt.types.DISTORTION_MODELS`; a frame carries its
:class:`~harvest_bt.types.Distortion`):

- ``none``: no distortion.
- ``brown_conrady``: the image is Brown–Conrady distorted (OpenCV's plumb-bob k1, k2, p1, p2, k3):
  undone by OpenCV's iterative ``undistortPointsIter``.
- ``inverse_brown_conrady``: librealsense's variant (the distortion applied to the distorted
  coordinates), undone by its own fixed-point iteration.
- ``kannala_brandt4``: the fisheye model (k1…k4), undone by OpenCV's ``fisheye.undistortPoints``.

``modified_brown_conrady`` and ``ftheta`` are refused when a camera reports them: librealsense itself
cannot back-project the first, and the second is a T265 model no harvest camera has.
"""

from __future__ import annotations

import numpy as np

from harvest_bt.types import Distortion

#: iterations of the fixed-point undistortion (librealsense uses 10; OpenCV's stop on 1e-12 or 100)
ITERATIONS = 10


def undistort_normalised(u: np.ndarray, K: np.ndarray, distortion: Distortion | None) -> np.ndarray:
    """Pixel(s) ``u`` ((2,) or (N, 2), distorted image) → undistorted normalised coordinates (x, y),
    the point on the z = 1 plane of the camera frame; with no distortion ``K⁻¹ [u; 1]``."""
    u = np.asarray(u, dtype=float)
    points = u.reshape(-1, 2)
    K = np.asarray(K, dtype=float)
    if distortion is None or distortion.is_zero:
        out = np.column_stack([(points[:, 0] - K[0, 2] - K[0, 1] * (points[:, 1] - K[1, 2]) / K[1, 1]) / K[0, 0],
                               (points[:, 1] - K[1, 2]) / K[1, 1]])
        return out.reshape(u.shape)
    c = np.asarray(distortion.coeffs, dtype=float)
    if distortion.model == "inverse_brown_conrady":
        x0 = (points[:, 0] - K[0, 2]) / K[0, 0]
        y0 = (points[:, 1] - K[1, 2]) / K[1, 1]
        x, y = x0.copy(), y0.copy()
        for _ in range(ITERATIONS):
            r2 = x * x + y * y
            icdist = 1.0 / (1.0 + ((c[4] * r2 + c[1]) * r2 + c[0]) * r2)
            xq, yq = x / icdist, y / icdist
            x = (x0 - (2 * c[2] * xq * yq + c[3] * (r2 + 2 * xq * xq))) * icdist
            y = (y0 - (2 * c[3] * xq * yq + c[2] * (r2 + 2 * yq * yq))) * icdist
        return np.column_stack([x, y]).reshape(u.shape)
    import cv2

    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    if distortion.model == "brown_conrady":
        out = cv2.undistortPointsIter(points[:, None, :], K, c, None, None, criteria)
    else:  # kannala_brandt4
        out = cv2.fisheye.undistortPoints(points[:, None, :], K, c[:4], criteria=criteria)
    return out[:, 0, :].reshape(u.shape)
