"""Intel RealSense (D405) camera backend: live device or a recorded file, through pyrealsense2.

Implements the :class:`~harvest_bt.drivers.interfaces.Camera` protocol with DESIGN §3 units: RGB
uint8 H×W×3, depth float32 metres (0 = no depth) aligned to the colour image, K the colour stream's
intrinsics (OpenCV camera frame), stamps in seconds. The D405 pitfalls of DESIGN §10 are handled
here once: the depth unit is read from the device (``get_depth_scale()``, 0.0001 m on a D405, never
assumed to be 1 mm), depth is aligned to colour with ``rs.align``, intrinsics come from the stream
profile.

Recordings: librealsense ≥ 2.57 records ROS2 ``.db3`` files (``rs.recorder`` refuses any other
extension) and still plays legacy ROS1 ``.bag`` files; both are accepted as ``bag=``.

pyrealsense2 is imported on first use, so importing this module never fails on a machine without it
(or without the libusb-1.0 it links against).
"""

from __future__ import annotations

import logging
from pathlib import Path
from types import ModuleType, TracebackType
from typing import Any

import numpy as np

from harvest_bt.drivers.interfaces import Clock
from harvest_bt.types import RGBDFrame

log = logging.getLogger(__name__)


class RealSenseError(RuntimeError):
    """A RealSense camera cannot be opened or streamed; the message is one line saying why."""


def _import_pyrealsense2() -> ModuleType:
    """Import pyrealsense2, turning its ImportError (often a missing libusb) into a RealSenseError."""
    try:
        import pyrealsense2
    except ImportError as err:
        raise RealSenseError(
            f"cannot import pyrealsense2 ({err}); install the system library libusb-1.0-0 "
            "(apt-get install libusb-1.0-0) and the Python package pyrealsense2"
        ) from None
    return pyrealsense2


def _one_line(err: BaseException) -> str:
    """librealsense's message for ``err`` on a single line."""
    return " ".join(str(err).split())


def _stream_offers(device: Any) -> dict[tuple[Any, Any], set[tuple[int, int, int]]]:
    """Every (stream, format) the device offers, mapped to its (width, height, fps) modes."""
    offers: dict[tuple[Any, Any], set[tuple[int, int, int]]] = {}
    for sensor in device.query_sensors():
        for profile in sensor.get_stream_profiles():
            if profile.is_video_stream_profile():
                video = profile.as_video_stream_profile()
                key = (video.stream_type(), video.format())
                offers.setdefault(key, set()).add((video.width(), video.height(), video.fps()))
    return offers


def _describe_offers(rs: ModuleType, offers: dict[tuple[Any, Any], set[tuple[int, int, int]]]) -> str:
    """The colour and depth modes on offer, compactly, for an error message."""
    parts = []
    for (stream, fmt), modes in sorted(offers.items(), key=lambda item: str(item[0])):
        if stream in (rs.stream.color, rs.stream.depth):
            listed = ", ".join(f"{w}x{h}@{fps}" for w, h, fps in sorted(modes, reverse=True))
            parts.append(f"{stream.name} {fmt.name}: {listed}")
    return "; ".join(parts) or "no colour or depth streams"


class RealSenseCamera:
    """A RealSense RGB-D camera (D405 by default expectations) or a recording of one.

    ``serial`` picks a connected device (default: the first one found); ``bag`` plays a recording
    instead, once (no repeat), in non-real-time mode unless ``realtime_playback`` (then frames the
    caller is too slow for are dropped, as with a live camera). Colour is streamed as rgb8, or as
    bgr8 converted to RGB when that is all a recording holds; depth as z16, both at
    ``width``×``height``@``fps``. ``align_to_color`` reprojects depth into the colour image, so the
    frame's K holds for both; without it depth keeps the depth stream's own geometry. ``clock``,
    when given, stamps frames with ``clock.now()`` instead of the camera's timestamps.

    The pipeline starts on the first :meth:`capture` or on :meth:`start`. After the last frame of a
    recording, :meth:`capture` returns None and :attr:`exhausted` is True.
    """

    def __init__(
        self,
        serial: str | None = None,
        width: int = 640,
        height: int = 480,
        fps: int = 30,
        bag: str | Path | None = None,
        align_to_color: bool = True,
        timeout_ms: int = 1000,
        clock: Clock | None = None,
        realtime_playback: bool = False,
    ) -> None:
        self.serial = serial
        self.width, self.height, self.fps = width, height, fps
        self.bag = Path(bag).expanduser() if bag is not None else None
        self.align_to_color = align_to_color
        self.timeout_ms = timeout_ms
        self.clock = clock
        self.realtime_playback = realtime_playback
        self.exhausted = False
        self._rs: ModuleType | None = None
        self._pipeline: Any = None
        self._playback: Any = None
        self._align: Any = None
        self._bgr = False
        self._K: np.ndarray | None = None
        self._depth_scale: float | None = None

    # -- lifecycle ---------------------------------------------------------------------------

    def start(self) -> None:
        """Open the device or recording and start streaming; a no-op when already started."""
        if self._pipeline is not None:
            return
        rs = self._rs = _import_pyrealsense2()
        pipeline = rs.pipeline()
        config = rs.config()
        if self.bag is not None:
            self._select_recording(config)
        else:
            self._select_device(rs, config)
        source = self._source_name()
        try:
            resolved = config.resolve(rs.pipeline_wrapper(pipeline))
        except RuntimeError as err:
            raise RealSenseError(f"cannot open {source}: {_one_line(err)}") from None
        offers = _stream_offers(resolved.get_device())
        color_format = self._pick_color_format(rs, offers, source)
        self._bgr = color_format == rs.format.bgr8
        config.enable_stream(rs.stream.color, self.width, self.height, color_format, self.fps)
        config.enable_stream(rs.stream.depth, self.width, self.height, rs.format.z16, self.fps)
        try:
            profile = pipeline.start(config)
        except RuntimeError as err:
            raise RealSenseError(f"cannot start {source}: {_one_line(err)}") from None
        try:
            device = profile.get_device()
            self._depth_scale = float(device.first_depth_sensor().get_depth_scale())
            intr = profile.get_stream(rs.stream.color).as_video_stream_profile().get_intrinsics()
        except RuntimeError as err:
            pipeline.stop()
            raise RealSenseError(f"{source} gives no depth scale or colour intrinsics: {_one_line(err)}") from None
        self._K = np.array([[intr.fx, 0.0, intr.ppx], [0.0, intr.fy, intr.ppy], [0.0, 0.0, 1.0]])
        if device.is_playback():
            self._playback = device.as_playback()
            self._playback.set_real_time(self.realtime_playback)
        self._align = rs.align(rs.stream.color) if self.align_to_color else None
        self._pipeline = pipeline
        self.exhausted = False
        log.info(
            "RealSense %s started: %dx%d@%d, colour %s, depth scale %g m, K=%s",
            source, self.width, self.height, self.fps, "bgr8" if self._bgr else "rgb8",
            self._depth_scale, self._K.tolist(),
        )

    def stop(self) -> None:
        """Stop streaming and release the device; safe to call repeatedly. A later capture restarts."""
        if self._pipeline is None:
            return
        pipeline, self._pipeline, self._playback, self._align = self._pipeline, None, None, None
        pipeline.stop()

    def __enter__(self) -> RealSenseCamera:
        self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    # -- properties --------------------------------------------------------------------------

    @property
    def intrinsics(self) -> np.ndarray:
        """3×3 K of the colour stream (the K of every frame), read from the stream profile."""
        if self._K is None:
            raise RealSenseError("RealSense camera not started: call start() or capture() first")
        return self._K.copy()

    @property
    def depth_scale(self) -> float:
        """Metres per depth unit, as reported by the device (0.0001 on a D405)."""
        if self._depth_scale is None:
            raise RealSenseError("RealSense camera not started: call start() or capture() first")
        return self._depth_scale

    # -- frames ------------------------------------------------------------------------------

    def capture(self) -> RGBDFrame | None:
        """The next RGB-D frame, or None when it is lost (timeout, missing stream) or a recording ended."""
        if self.exhausted:
            return None
        self.start()
        ok, frames = self._pipeline.try_wait_for_frames(self.timeout_ms)
        if not ok:
            if self._playback is not None and self._playback.current_status() == self._rs.playback_status.stopped:
                self.exhausted = True
                log.info("RealSense recording %s: no more frames", self.bag)
            else:
                log.warning("RealSense: no frames within %d ms (frame lost)", self.timeout_ms)
            return None
        if self._align is not None:
            frames = self._align.process(frames)
        color, depth = frames.get_color_frame(), frames.get_depth_frame()
        if not color or not depth:
            log.warning("RealSense: frameset without %s (frame lost)", "colour" if not color else "depth")
            return None
        rgb = np.asanyarray(color.get_data())
        rgb = rgb[..., ::-1].copy() if self._bgr else rgb.copy()
        metres = np.asanyarray(depth.get_data()).astype(np.float32) * np.float32(self._depth_scale)
        stamp = self.clock.now() if self.clock is not None else color.get_timestamp() / 1000.0
        return RGBDFrame(rgb=rgb, depth=metres, K=self._K.copy(), stamp=float(stamp))

    # -- opening -----------------------------------------------------------------------------

    def _source_name(self) -> str:
        """What is being opened, for messages."""
        if self.bag is not None:
            return f"recording {self.bag}"
        return f"device {self.serial}" if self.serial else "device"

    def _select_recording(self, config: Any) -> None:
        """Point ``config`` at the recording, failing clearly when the file is not there."""
        if not self.bag.is_file():
            raise RealSenseError(f"RealSense recording not found: {self.bag}")
        config.enable_device_from_file(str(self.bag), repeat_playback=False)

    def _select_device(self, rs: ModuleType, config: Any) -> None:
        """Point ``config`` at the requested (or first) connected device, failing clearly when absent."""
        found = {
            dev.get_info(rs.camera_info.serial_number): dev.get_info(rs.camera_info.name)
            for dev in rs.context().query_devices()
        }
        connected = ", ".join(f"{s} ({name})" for s, name in found.items()) or "none"
        if not found:
            wanted = f" with serial {self.serial}" if self.serial else ""
            raise RealSenseError(f"no RealSense device{wanted} found; connected: none")
        if self.serial is not None and self.serial not in found:
            raise RealSenseError(f"RealSense device with serial {self.serial} not found; connected: {connected}")
        self.serial = self.serial or next(iter(found))
        config.enable_device(self.serial)

    def _pick_color_format(
        self, rs: ModuleType, offers: dict[tuple[Any, Any], set[tuple[int, int, int]]], source: str
    ) -> Any:
        """rgb8 if offered at the requested mode, else bgr8, with z16 depth; else a clear error."""
        mode = (self.width, self.height, self.fps)
        if mode in offers.get((rs.stream.depth, rs.format.z16), set()):
            for fmt in (rs.format.rgb8, rs.format.bgr8):
                if mode in offers.get((rs.stream.color, fmt), set()):
                    return fmt
        raise RealSenseError(
            f"{source} has no rgb8/bgr8 colour and z16 depth at {self.width}x{self.height}@{self.fps}; "
            f"available: {_describe_offers(rs, offers)}"
        )
