"""Intel RealSense (D405) camera backend: live device or a recorded file, through pyrealsense2.

Implements the :class:`~harvest_bt.interfaces.Camera` protocol with docs/design.md §3 units: RGB
uint8 H×W×3, depth float32 metres (0 = no depth) aligned to the colour image, K the colour stream's
intrinsics (OpenCV camera frame) and its lens distortion (model and coefficients, kept on every frame
and undone where eq. (6) back-projects), stamps in seconds. The D405 pitfalls of docs/design.md §10 are handled
here once: the depth unit is read from the device (``get_depth_scale()``, 0.0001 m on a D405, never
assumed to be 1 mm), depth is aligned to colour with ``rs.align``, intrinsics come from the stream
profile.

Recordings: librealsense ≥ 2.57 records ROS2 ``.db3`` files (``rs.recorder`` refuses any other
extension) and still plays legacy ROS1 ``.bag`` files; both are accepted as ``bag=``. Only ``.db3``
is tested: this librealsense cannot write a ``.bag`` for a test to play.

pyrealsense2 is imported on first use, so importing this module never fails on a machine without it
(or without the libusb-1.0 it links against).
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path
from types import ModuleType, TracebackType
from typing import Any

import numpy as np

from harvest_bt.interfaces import Clock
from harvest_bt.types import Distortion, RGBDFrame

log = logging.getLogger(__name__)

_Offers = dict[tuple[Any, Any], set[tuple[int, int, int]]]
"""(stream, format) → the (width, height, fps) modes a device offers it in."""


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


def _stream_offers(device: Any) -> _Offers:
    """Every video (stream, format) the device offers, with its modes."""
    offers: _Offers = {}
    for sensor in device.query_sensors():
        for profile in sensor.get_stream_profiles():
            if profile.is_video_stream_profile():
                video = profile.as_video_stream_profile()
                key = (video.stream_type(), video.format())
                offers.setdefault(key, set()).add((video.width(), video.height(), video.fps()))
    return offers


def _describe_offers(rs: ModuleType, offers: _Offers) -> str:
    """The colour and depth modes on offer, compactly, for an error message."""
    parts = []
    for (stream, fmt), modes in sorted(offers.items(), key=lambda item: str(item[0])):
        if stream in (rs.stream.color, rs.stream.depth):
            listed = ", ".join(f"{w}x{h}@{fps}" for w, h, fps in sorted(modes, reverse=True))
            parts.append(f"{stream.name} {fmt.name}: {listed}")
    return "; ".join(parts) or "no colour or depth streams"


class RealSenseCamera:
    """A RealSense RGB-D camera (a D405 on the harvester) or a recording of one.

    ``serial`` picks a connected device (default: the first one found, whose serial ``serial``
    then holds). ``bag`` plays a recording instead, once (no repeat) and in non-real-time mode,
    so every recorded frame comes back however slow the caller; ``realtime_playback`` replays at
    the recorded pace and drops what the caller is too slow for, as a live camera does. Colour is
    streamed as rgb8, or as bgr8 converted to RGB when that is all a recording holds; depth as
    z16; both at ``width``×``height``@``fps``. ``align_to_color`` reprojects depth into the colour
    image, so the frame's K holds for both; without it depth keeps the depth stream's geometry.
    ``clock``, when given, stamps frames with ``clock.now()`` instead of the camera's timestamps.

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
        self._distortion: Distortion | None = None
        self._depth_scale: float | None = None
        self._last_ms = (-math.inf, -math.inf)  # colour, depth timestamps last delivered

    # -- lifecycle ---------------------------------------------------------------------------

    def start(self) -> None:
        """Open the device or recording and start streaming; a no-op when already started."""
        if self._pipeline is not None:
            return
        rs = self._rs = _import_pyrealsense2()
        config = rs.config()
        if self.bag is not None:
            context, device = self._open_recording(rs, config)
        else:
            context, device = self._open_device(rs, config)
        source = self._source_name()
        offers = _stream_offers(device)
        color_format = self._pick_color_format(rs, offers, source)
        self._bgr = color_format == rs.format.bgr8
        config.enable_stream(rs.stream.color, self.width, self.height, color_format, self.fps)
        config.enable_stream(rs.stream.depth, self.width, self.height, rs.format.z16, self.fps)
        # The pipeline streams the device opened here, so a playback is already set up (paused, in
        # the requested timing mode) when its sensors start.
        pipeline = rs.pipeline(context)
        pipeline.set_device(device)
        try:
            profile = pipeline.start(config)
        except RuntimeError as err:
            raise RealSenseError(f"cannot start {source}: {_one_line(err)}") from None
        try:
            self._depth_scale = float(device.first_depth_sensor().get_depth_scale())
            intr = profile.get_stream(rs.stream.color).as_video_stream_profile().get_intrinsics()
        except RuntimeError as err:
            pipeline.stop()
            reason = _one_line(err)
            raise RealSenseError(f"{source}: no depth scale or colour intrinsics: {reason}") from None
        self._K = np.array([[intr.fx, 0.0, intr.ppx], [0.0, intr.fy, intr.ppy], [0.0, 0.0, 1.0]])
        try:
            self._distortion = Distortion(model=intr.model.name, coeffs=tuple(float(c) for c in intr.coeffs))
        except ValueError as err:
            pipeline.stop()
            raise RealSenseError(f"{source}: colour stream: {err}") from None
        self._align = rs.align(rs.stream.color) if self.align_to_color else None
        self._last_ms = (-math.inf, -math.inf)
        self.exhausted = False
        self._pipeline = pipeline
        if device.is_playback():
            self._playback = device.as_playback()
            self._playback.resume()
        log.info(
            "RealSense %s started: %dx%d@%d, colour %s, depth scale %g m, K=%s, distortion %s",
            source, self.width, self.height, self.fps, "bgr8" if self._bgr else "rgb8",
            self._depth_scale, self._K.tolist(), self._distortion.describe(),
        )

    def stop(self) -> None:
        """Stop streaming and release the device; safe to call repeatedly.

        :meth:`start` opens it again: a recording then plays from its first frame.
        """
        if self._pipeline is None:
            return
        pipeline, self._pipeline, self._playback, self._align = self._pipeline, None, None, None
        pipeline.stop()

    def close(self) -> None:
        """Release the device at the end of a run (``Drivers.close``): :meth:`stop`."""
        self.stop()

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
    def distortion(self) -> Distortion:
        """The colour stream's lens distortion (model and coefficients), as the device reports it: on
        every frame, undone where eq. (6) back-projects (:mod:`harvest_bt.method.distortion`)."""
        if self._distortion is None:
            raise RealSenseError("RealSense camera not started: call start() or capture() first")
        return self._distortion

    @property
    def depth_scale(self) -> float:
        """Metres per depth unit, as reported by the device (0.0001 on a D405)."""
        if self._depth_scale is None:
            raise RealSenseError("RealSense camera not started: call start() or capture() first")
        return self._depth_scale

    # -- frames ------------------------------------------------------------------------------

    def capture(self) -> RGBDFrame | None:
        """The next RGB-D frame, or None when it is lost (timeout, missing stream) or a recording ended.

        The pipeline also hands out framesets that pair a new frame of one stream with the last
        frame of the other (whenever a frame arrives before its partner): a frameset holding a frame
        already delivered is passed over, within the timeout, so every frame comes once and a
        playback yields each recorded colour/depth pair.
        """
        if self.exhausted:
            return None
        self.start()
        rs = self._rs
        deadline = time.monotonic() + self.timeout_ms / 1000.0
        while True:
            remaining_ms = int((deadline - time.monotonic()) * 1000.0)
            ok, frames = (False, None)
            if remaining_ms > 0:
                ok, frames = self._pipeline.try_wait_for_frames(remaining_ms)
            if not ok:
                playback = self._playback
                if playback is not None and playback.current_status() == rs.playback_status.stopped:
                    self.exhausted = True
                    log.info("RealSense recording %s: no more frames", self.bag)
                else:
                    log.warning("RealSense: no new frames within %d ms (frame lost)", self.timeout_ms)
                return None
            color, depth = frames.get_color_frame(), frames.get_depth_frame()
            if not color or not depth:
                missing = "colour" if not color else "depth"
                log.warning("RealSense: frameset without %s (frame lost)", missing)
                return None
            color_ms, depth_ms = color.get_timestamp(), depth.get_timestamp()
            if color_ms > self._last_ms[0] and depth_ms > self._last_ms[1]:
                break
        self._last_ms = (color_ms, depth_ms)
        if self._align is not None:
            depth = self._align.process(frames).get_depth_frame()
        rgb = np.asanyarray(color.get_data())
        rgb = rgb[..., ::-1].copy() if self._bgr else rgb.copy()
        metres = np.asanyarray(depth.get_data()).astype(np.float32) * np.float32(self._depth_scale)
        stamp = self.clock.now() if self.clock is not None else color_ms / 1000.0
        return RGBDFrame(rgb=rgb, depth=metres, K=self._K.copy(), stamp=float(stamp), distortion=self._distortion)

    # -- opening -----------------------------------------------------------------------------

    def _source_name(self) -> str:
        """What is being opened, for messages."""
        if self.bag is not None:
            return f"recording {self.bag}"
        return f"device {self.serial}" if self.serial else "device"

    def _open_recording(self, rs: ModuleType, config: Any) -> tuple[Any, Any]:
        """Load the recording into a fresh context as a paused playback device.

        Paused, because a playback starts reading when its first sensor starts: frames of a sensor
        the pipeline has not started yet would be lost. In the requested timing mode from the
        outset, because a real-time playback drops frames the consumer is not waiting for.
        ``repeat_playback=False`` on the config stops the pipeline from rewinding at the end.
        """
        if not self.bag.is_file():
            raise RealSenseError(f"RealSense recording not found: {self.bag}")
        context = rs.context()
        try:
            device = context.load_device(str(self.bag))
        except RuntimeError as err:
            raise RealSenseError(f"cannot open recording {self.bag}: {_one_line(err)}") from None
        playback = device.as_playback()
        playback.set_real_time(self.realtime_playback)
        playback.pause()
        config.enable_device_from_file(str(self.bag), repeat_playback=False)
        return context, device

    def _open_device(self, rs: ModuleType, config: Any) -> tuple[Any, Any]:
        """The requested (or first) connected device, failing clearly when it is absent."""
        context = rs.context()
        devices = {dev.get_info(rs.camera_info.serial_number): dev for dev in context.query_devices()}
        if not devices:
            wanted = f" with serial {self.serial}" if self.serial else ""
            raise RealSenseError(f"no RealSense device{wanted} found; connected: none")
        if self.serial is not None and self.serial not in devices:
            connected = ", ".join(f"{s} ({d.get_info(rs.camera_info.name)})" for s, d in devices.items())
            raise RealSenseError(
                f"RealSense device with serial {self.serial} not found; connected: {connected}"
            )
        self.serial = self.serial or next(iter(devices))
        config.enable_device(self.serial)
        return context, devices[self.serial]

    def _pick_color_format(self, rs: ModuleType, offers: _Offers, source: str) -> Any:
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
