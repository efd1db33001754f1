"""RGB-D + instance segmentation from the wrist camera of the simulated canopy, with D405-like depth.

:class:`SimRenderer` keeps one :class:`mujoco.Renderer` and renders the world's ``"wrist"`` camera in
three passes over one scene update: colour, depth (MuJoCo's linearised z-buffer = distance along the
optical axis, i.e. the planar depth of docs/design.md §3) and segmentation (geom id per pixel, mapped to fruit
ids). The depth is then made to look like a RealSense D405's:

- **range clipping**: no depth nearer than ``near`` (0.07 m, the D405's minimum) or beyond ``far``;
  the background (rendered at the GL far plane, 4 m) falls beyond ``far`` and gets 0;
- **noise**: zero-mean Gaussian with std ``depth_noise``·z² (stereo error grows with z²);
- **edge holes**: pixels within ``edge_holes`` px of a depth discontinuity (a jump of more than
  ``edge_threshold`` between neighbours) get 0, as stereo matching fails on occlusion edges;
- optional random ``dropout`` of isolated pixels.

0 means "no depth" (docs/design.md §3). The noise-free, clipped depth is kept as ``depth_true`` for ground
truth. ``K`` is exact: the MuJoCo camera is built from the same intrinsics (see :mod:`.world`).

Importing this module does not import MuJoCo (:class:`CameraConfig` is plain data, used by the layout
generator too); :class:`SimRenderer` does. It sets no environment: without a display, the process
must set ``MUJOCO_GL=egl`` (or ``osmesa``) before MuJoCo is first imported, and :class:`SimRenderer`
says so when neither is there.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CameraConfig:
    """The wrist camera: D405-like intrinsics (OpenCV convention: pixel centres at integer (u, v)),
    range and depth-noise model. ``seed`` seeds the noise (each frame draws fresh noise)."""

    width: int = 640
    height: int = 480
    fx: float = 386.0
    fy: float = 386.0
    cx: float = 320.0
    cy: float = 240.0
    near: float = 0.07
    far: float = 1.5
    depth_noise: float = 0.001      # std = depth_noise · z² (m); 0 disables
    edge_holes: int = 2             # px dropped on each side of a depth discontinuity; 0 disables
    edge_threshold: float = 0.03    # m: a neighbour-to-neighbour jump above this is a discontinuity
    dropout: float = 0.0            # fraction of pixels dropped at random
    seed: int = 0

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fovy(self) -> float:
        """Vertical field of view (degrees) equivalent to ``fy`` and ``height``."""
        return math.degrees(2.0 * math.atan(self.height / (2.0 * self.fy)))


@dataclass
class RenderOutput:
    """One rendered frame.

    ``rgb`` uint8 H×W×3; ``depth`` float32 H×W metres as the sensor gives it (noise, holes, clipping;
    0 = no depth); ``depth_true`` the same without noise or holes (clipped); ``segmentation`` int32
    H×W fruit id per pixel (−1 elsewhere); ``leaf_mask`` bool H×W; ``K`` 3×3; ``T_BC`` 4×4 optical
    frame pose at capture; ``stamp`` the world's sim time; ``depth_raw`` float32 H×W the rendered
    depth before any clipping (the GL far plane where nothing was drawn: the sky), which tells
    render-frames where the far background is.
    """

    rgb: np.ndarray
    depth: np.ndarray
    depth_true: np.ndarray
    segmentation: np.ndarray
    leaf_mask: np.ndarray
    K: np.ndarray
    T_BC: np.ndarray
    stamp: float
    depth_raw: np.ndarray | None = None

    def to_frame(self):
        """As a :class:`harvest_bt.types.RGBDFrame` (rgb, depth, K, stamp, T_BC)."""
        from harvest_bt.types import RGBDFrame

        return RGBDFrame(rgb=self.rgb, depth=self.depth, K=self.K.copy(), stamp=self.stamp, T_BC=self.T_BC.copy())


class SimRenderer:
    """Renders a :class:`~.world.SimWorld`'s wrist camera.

    ``camera_config`` defaults to the world's. A config with other intrinsics is written into the
    model's camera (the world has one wrist camera: the last renderer built sets it). One
    :class:`mujoco.Renderer` is created and reused; call :meth:`close` (or use as a context manager)
    to free its GL context. ``image_effects``, a callable on the colour image (uint8 H×W×3 → the
    same), makes the colour pass look like another camera's (:class:`~.appearance.ImageEffects`:
    exposure, white balance, blur, noise); it draws from its own generator, not the depth noise's.
    """

    def __init__(self, world, camera_config: CameraConfig | None = None,
                 image_effects: Callable[[np.ndarray], np.ndarray] | None = None):
        _check_gl_backend()
        import mujoco

        self._mj = mujoco
        self.world = world
        self.config = camera_config if camera_config is not None else world.camera_config
        cfg = self.config
        m = world.model
        if cfg.width > m.vis.global_.offwidth or cfg.height > m.vis.global_.offheight:
            raise ValueError(f"camera {cfg.width}×{cfg.height} exceeds the model's offscreen buffer "
                             f"{m.vis.global_.offwidth}×{m.vis.global_.offheight}; build the world with this camera")
        cam = world.camera_id
        m.cam_resolution[cam] = [cfg.width, cfg.height]
        m.cam_sensorsize[cam] = [cfg.width * 1e-5, cfg.height * 1e-5]
        m.cam_intrinsic[cam] = [cfg.fx * 1e-5, cfg.fy * 1e-5,
                                ((cfg.width - 1) / 2.0 - cfg.cx) * 1e-5, ((cfg.height - 1) / 2.0 - cfg.cy) * 1e-5]
        m.cam_fovy[cam] = cfg.fovy
        self.renderer = mujoco.Renderer(m, height=cfg.height, width=cfg.width)
        self.rng = np.random.default_rng(cfg.seed)
        self.image_effects = image_effects
        self._fruit_lut = world.geom_fruit_id.astype(np.int32)
        self._leaf_lut = world.leaf_geom_mask.copy()
        self._kernel = None
        if cfg.edge_holes > 0:
            k = 2 * cfg.edge_holes - 1
            self._kernel = np.ones((k, k), np.uint8)

    @property
    def K(self) -> np.ndarray:
        return self.config.K

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def colour(self) -> np.ndarray:
        """The colour pass alone of the current state (H×W×3 uint8), the same pixels as ``render().rgb``;
        no depth or segmentation pass, no noise drawn: for recorders that need the view at every
        control step without changing the run."""
        self.renderer.update_scene(self.world.data, camera=self.world.camera_id)
        rgb = self.renderer.render()
        return self.image_effects(rgb) if self.image_effects is not None else rgb

    def fruit_segmentation(self) -> np.ndarray:
        """The segmentation pass alone of the current state (H×W int32: fruit id, −1 elsewhere), as
        ``render().segmentation``; for recorders that need the fruit masks without a full frame."""
        self.renderer.update_scene(self.world.data, camera=self.world.camera_id)
        return self._segmentation_pass()[0]

    def _segmentation_pass(self) -> tuple[np.ndarray, np.ndarray]:
        """(fruit-id segmentation, leaf mask) of the scene already updated in the renderer."""
        r, mujoco = self.renderer, self._mj
        r.enable_segmentation_rendering()
        seg = r.render()
        r.disable_segmentation_rendering()
        objid, objtype = seg[..., 0], seg[..., 1]
        is_geom = (objtype == int(mujoco.mjtObj.mjOBJ_GEOM)) & (objid >= 0)
        gid = np.where(is_geom, objid, 0)
        return np.where(is_geom, self._fruit_lut[gid], -1).astype(np.int32), is_geom & self._leaf_lut[gid]

    def render(self) -> RenderOutput:
        """Render the current state of the world from the wrist camera."""
        world, r, cfg = self.world, self.renderer, self.config
        r.update_scene(world.data, camera=world.camera_id)
        rgb = r.render().copy()
        if self.image_effects is not None:
            rgb = self.image_effects(rgb)
        shadow = self._mj.mjtRndFlag.mjRND_SHADOW
        cast = r.scene.flags[shadow]
        r.scene.flags[shadow] = 0   # depth and segmentation need no shadow map (a render pass less)
        try:
            r.enable_depth_rendering()
            depth_gl = np.asarray(r.render(), dtype=np.float32)
            r.disable_depth_rendering()
            segmentation, leaf_mask = self._segmentation_pass()
        finally:
            r.scene.flags[shadow] = cast

        out_of_range = (depth_gl < cfg.near) | (depth_gl > cfg.far) | ~np.isfinite(depth_gl)
        depth_true = np.where(out_of_range, np.float32(0.0), depth_gl).astype(np.float32)
        depth = self._sensor_depth(depth_true)
        return RenderOutput(rgb=rgb, depth=depth, depth_true=depth_true, segmentation=segmentation,
                            leaf_mask=leaf_mask, K=cfg.K, T_BC=world.camera_pose(), stamp=world.time,
                            depth_raw=depth_gl)

    def _sensor_depth(self, depth_true: np.ndarray) -> np.ndarray:
        import cv2

        cfg = self.config
        depth = depth_true.copy()
        valid = depth > 0
        if cfg.depth_noise > 0:
            noise = self.rng.standard_normal(depth.shape, dtype=np.float32)
            depth += noise * (np.float32(cfg.depth_noise) * depth_true * depth_true)
        if self._kernel is not None:
            # A discontinuity: the 3×3 max − min of the depth (no-depth pixels read as the far range)
            # exceeds the threshold; holes grow edge_holes px around it on both sides.
            d = np.where(valid, depth_true, np.float32(cfg.far * 2))
            k3 = np.ones((3, 3), np.uint8)
            jump = (cv2.dilate(d, k3) - cv2.erode(d, k3)) > cfg.edge_threshold
            if cfg.edge_holes > 1:
                jump = cv2.dilate(jump.view(np.uint8), self._kernel).view(bool)
            valid &= ~jump
        if cfg.dropout > 0:
            valid &= self.rng.random(depth.shape, dtype=np.float32) >= cfg.dropout
        depth[~valid] = 0.0
        # Noise must not push a pixel out of the camera's range either.
        depth[(depth < cfg.near) | (depth > cfg.far)] = 0.0
        return depth


def _check_gl_backend() -> None:
    """RuntimeError (one line) when nothing can give MuJoCo an OpenGL context: Linux, no
    ``MUJOCO_GL`` and no X or Wayland display (MuJoCo would pick GLFW and fail deep inside)."""
    if (sys.platform.startswith("linux") and not os.environ.get("MUJOCO_GL")
            and not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY")):
        raise RuntimeError("no display for MuJoCo rendering: set MUJOCO_GL=egl (or osmesa) before starting")
