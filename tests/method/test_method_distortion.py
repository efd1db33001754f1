"""Lens distortion undone for eq. (6): each supported model against librealsense's own deprojection
(``rs2_deproject_pixel_to_point``), the zero cases by hand, and the refused models."""

from __future__ import annotations

import numpy as np
import pytest

from harvest_bt.method.distortion import undistort_normalised
from harvest_bt.method.perception import backproject
from harvest_bt.types import Distortion

K = np.array([[386.0, 0.0, 321.25], [0.0, 385.5, 239.75], [0.0, 0.0, 1.0]])
PIXELS = np.array([[600.0, 20.0], [321.25, 239.75], [100.0, 400.0], [330.0, 250.0], [5.0, 5.0]])
LENSES = {
    "brown_conrady": (-0.0552, 0.0651, 0.00081, -0.00049, -0.0212),
    "inverse_brown_conrady": (-0.0552, 0.0651, 0.00081, -0.00049, -0.0212),
    "kannala_brandt4": (-0.01, 0.04, -0.03, 0.005, 0.0),
}


@pytest.mark.parametrize("model", sorted(LENSES))
def test_each_model_matches_librealsense(model):
    rs = pytest.importorskip("pyrealsense2", reason="pyrealsense2 cannot be imported")
    intr = rs.intrinsics()
    intr.width, intr.height = 640, 480
    intr.fx, intr.fy, intr.ppx, intr.ppy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    intr.model, intr.coeffs = getattr(rs.distortion, model), list(LENSES[model])
    distortion = Distortion(model, LENSES[model])
    xy = undistort_normalised(PIXELS, K, distortion)
    for pixel, (x, y) in zip(PIXELS, xy):
        expected = rs.rs2_deproject_pixel_to_point(intr, pixel.tolist(), 1.0)
        np.testing.assert_allclose([x, y], expected[:2], atol=2e-6)  # librealsense computes in float32
        np.testing.assert_allclose(backproject(pixel, 0.7, K, distortion), 0.7 * np.array([x, y, 1.0]))


def test_no_or_zero_distortion_is_the_pinhole():
    pinhole = np.linalg.solve(K, np.column_stack([PIXELS, np.ones(len(PIXELS))]).T).T[:, :2]
    for distortion in (None, Distortion("none", (0.1,) * 5), Distortion("brown_conrady", (0.0,) * 5)):
        np.testing.assert_allclose(undistort_normalised(PIXELS, K, distortion), pinhole, atol=1e-12)
        np.testing.assert_allclose(backproject(PIXELS[0], 0.5, K, distortion), 0.5 * np.append(pinhole[0], 1.0))
    assert not Distortion("kannala_brandt4", (0.0,) * 5).is_zero  # a fisheye is never the pinhole


def test_the_principal_point_is_unmoved_and_a_corner_moves_outwards():
    """Barrel distortion (k1 < 0) pulls the corners in: undone, a corner pixel's ray spreads out."""
    distortion = Distortion("brown_conrady", LENSES["brown_conrady"])
    centre = undistort_normalised(K[:2, 2], K, distortion)
    np.testing.assert_allclose(centre, [0.0, 0.0], atol=1e-12)
    corner = PIXELS[4]
    pinhole = np.linalg.solve(K, [*corner, 1.0])[:2]
    assert np.linalg.norm(undistort_normalised(corner, K, distortion)) > np.linalg.norm(pinhole)


@pytest.mark.parametrize("model, coeffs, message", [
    ("modified_brown_conrady", (0.0,) * 5, "cannot be undone for back-projection"),
    ("ftheta", (0.0,) * 5, "cannot be undone for back-projection"),
    ("brown_conrady", (0.1, 0.2), "needs 5 finite coefficients"),
    ("brown_conrady", (0.1, float("nan"), 0, 0, 0), "needs 5 finite coefficients"),
])
def test_refused_models_and_coefficients(model, coeffs, message):
    with pytest.raises(ValueError, match=message):
        Distortion(model, coeffs)
