"""A RealSense D405 recording made without hardware, for the driver tests and the look-only profile.

A pyrealsense2 software device (a depth sensor and a colour sensor with known intrinsics, a
depth→colour extrinsic and depth units of 0.0001 m, like a D405) is recorded through
``rs.recorder``. librealsense 2.59 records ROS2 ``.db3`` files only (``rs.recorder`` rejects a
``.bag`` name), so the recordings are ``.db3``.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyrealsense2 as rs

W, H, FPS = 640, 480, 30
N_FRAMES = 5
DEPTH_UNITS = 0.0001  # metres per unit, as on a D405: 5000 units = 0.5 m (5 m if read as mm)
Z_UNITS = 5000
Z_M = 0.5
COLOR_K = (386.0, 385.5, 321.25, 239.75)  # fx, fy, ppx, ppy
DEPTH_K = (420.0, 420.0, 318.0, 242.0)
T_DEPTH_TO_COLOR = (0.01, 0.0, 0.0)  # metres
HOLE = (slice(200, 280), slice(280, 360))  # depth pixels with no depth (rows, columns)
T0_MS = 1000.0


def _intrinsics(fx: float, fy: float, ppx: float, ppy: float, model: rs.distortion = rs.distortion.none,
                coeffs: tuple[float, ...] = (0.0,) * 5) -> rs.intrinsics:
    intr = rs.intrinsics()
    intr.width, intr.height = W, H
    intr.fx, intr.fy, intr.ppx, intr.ppy = fx, fy, ppx, ppy
    intr.model = model
    intr.coeffs = list(coeffs)
    return intr


def _stream(kind: rs.stream, uid: int, fmt: rs.format, bpp: int, intr: rs.intrinsics) -> rs.video_stream:
    stream = rs.video_stream()
    stream.type, stream.index, stream.uid = kind, 0, uid
    stream.width, stream.height, stream.fps = W, H, FPS
    stream.bpp, stream.fmt, stream.intrinsics = bpp, fmt, intr
    return stream


def depth_units_image() -> np.ndarray:
    """The injected z16 image: Z_UNITS everywhere but a hole of zeros."""
    depth = np.full((H, W), Z_UNITS, np.uint16)
    depth[HOLE] = 0
    return depth


def rgb_image(n: int) -> np.ndarray:
    """Frame n's colour in RGB order: distinct channels, a left/right split, n in the blue channel."""
    rgb = np.empty((H, W, 3), np.uint8)
    rgb[..., 0] = 200
    rgb[..., 1] = 100
    rgb[:, W // 2 :, 1] = 50
    rgb[..., 2] = 10 + n
    return rgb


def record(path: Path, color_format: rs.format = rs.format.rgb8, colour: Callable[[int], np.ndarray] | None = None,
           depth: np.ndarray | None = None, n_frames: int = N_FRAMES,
           color_distortion: tuple[rs.distortion, tuple[float, ...]] | None = None) -> Path:
    """Record ``n_frames`` synchronised depth + colour frames from a software device to ``path``:
    colour frame n is ``colour(n)`` (RGB, H×W×3; default :func:`rgb_image`), depth the z16 image
    ``depth`` (default :func:`depth_units_image`); the colour stream reports ``color_distortion``
    (model, five coefficients; default none).

    The sensors are opened and started through the recorder's own sensor wrappers (that is what
    records); frames are injected into the software sensors. The file is complete once the
    recorder and its sensors are released.
    """
    device = rs.software_device()
    device.register_info(rs.camera_info.name, "Software D405")
    device.register_info(rs.camera_info.serial_number, "000000000405")
    depth_sensor = device.add_sensor("Stereo Module")
    color_sensor = device.add_sensor("RGB Camera")
    # A software sensor supports no option until registered; set_option(depth_units) would raise.
    depth_sensor.add_read_only_option(rs.option.depth_units, DEPTH_UNITS)
    depth_stream = _stream(rs.stream.depth, 0, rs.format.z16, 2, _intrinsics(*DEPTH_K))
    color_stream = _stream(rs.stream.color, 1, color_format, 3, _intrinsics(*COLOR_K, *(color_distortion or ())))
    depth_profile = rs.video_stream_profile(depth_sensor.add_video_stream(depth_stream))
    color_profile = rs.video_stream_profile(color_sensor.add_video_stream(color_stream))
    extrinsics = rs.extrinsics()
    extrinsics.rotation = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    extrinsics.translation = list(T_DEPTH_TO_COLOR)
    depth_profile.register_extrinsics_to(color_profile, extrinsics)

    recorder = rs.recorder(str(path), device)
    rec_depth, rec_color = recorder.query_sensors()
    recorded = threading.Semaphore(0)
    rec_depth.open(depth_profile)
    rec_color.open(color_profile)
    rec_depth.start(lambda frame: recorded.release())
    rec_color.start(lambda frame: recorded.release())
    depth = depth_units_image() if depth is None else np.ascontiguousarray(depth, np.uint16)
    colour = colour or rgb_image
    for n in range(n_frames):
        time.sleep(1.0 / FPS)  # a camera's pace: real-time playback replays the recorder's clock
        color = np.ascontiguousarray(colour(n), np.uint8)
        if color_format == rs.format.bgr8:
            color = np.ascontiguousarray(color[..., ::-1])
        streams = ((depth_sensor, depth_profile, depth, 2), (color_sensor, color_profile, color, 3))
        for sensor, profile, pixels, bpp in streams:
            frame = rs.software_video_frame()
            frame.pixels, frame.bpp, frame.stride = pixels, bpp, W * bpp
            frame.timestamp = T0_MS + n * 1000.0 / FPS
            frame.domain = rs.timestamp_domain.hardware_clock
            frame.frame_number = n
            frame.profile = profile
            if sensor is depth_sensor:
                frame.depth_units = DEPTH_UNITS
            sensor.on_video_frame(frame)
    for _ in range(2 * n_frames):
        assert recorded.acquire(timeout=5), "the recorder did not pass every injected frame on"
    for sensor in (rec_depth, rec_color):
        sensor.stop()
        sensor.close()
    del rec_depth, rec_color, recorder
    assert path.stat().st_size > 0
    return path


