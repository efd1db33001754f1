"""The home camera's view of the canopy, for the layout generator: projection and visibility helpers.

The generator places front leaves between a fruit and this camera and keeps every fruit's disc in
its image; :class:`HomeView` is a plain pinhole model of the wrist camera at the home pose
(:func:`~.home.home_camera_pose`), with no rendering.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from .home import home_camera_pose
from .render import CameraConfig


class HomeView:
    """A pinhole view from the home camera pose with the intrinsics of ``camera`` (default
    :class:`~.render.CameraConfig`)."""

    def __init__(self, camera: CameraConfig | None = None) -> None:
        camera = camera if camera is not None else CameraConfig()
        self.K = np.asarray(camera.K, float)
        self.width, self.height = int(camera.width), int(camera.height)
        self.T_BC = home_camera_pose()
        self.R = self.T_BC[:3, :3]
        self.o = self.T_BC[:3, 3]

    def to_cam(self, p: ArrayLike) -> np.ndarray:
        """Base-frame points ``p`` in the camera frame."""
        return (np.asarray(p, float) - self.o) @ self.R

    def project(self, p: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (k×2) and camera-frame z (k) of the points ``p`` (k×3 or 3)."""
        pc = np.atleast_2d(self.to_cam(p))
        z = pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = np.stack([self.K[0, 0] * pc[:, 0] / z + self.K[0, 2], self.K[1, 1] * pc[:, 1] / z + self.K[1, 2]], 1)
        return uv, z

    def disc(self, centre: ArrayLike, radius: float) -> tuple[np.ndarray, float, float]:
        """Projected centre (px), approximate apparent radius (px) and centre depth of a sphere."""
        uv, z = self.project(centre)
        dist = float(np.linalg.norm(np.asarray(centre, float) - self.o))
        ang = math.asin(min(0.999, radius / dist))
        return uv[0], float(self.K[0, 0] * math.tan(ang) * dist / max(z[0], 1e-6)), float(z[0])
