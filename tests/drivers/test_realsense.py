"""RealSense driver against recordings made here, without hardware.

Each recording is made at run time from a pyrealsense2 software device (a depth sensor and a colour
sensor with known intrinsics, a depth→colour extrinsic and depth units of 0.0001 m, like a D405)
through ``rs.recorder``, then played back through :class:`RealSenseCamera`. librealsense 2.59
records ROS2 ``.db3`` files only (``rs.recorder`` rejects a ``.bag`` name), so the recordings are
``.db3``; the driver plays legacy ROS1 ``.bag`` files through the same call, untested here.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rs = pytest.importorskip(
    "pyrealsense2", reason="pyrealsense2 cannot be imported (is libusb-1.0-0 installed?)"
)

from harvest_bt.interfaces import Camera  # noqa: E402
from harvest_bt.drivers.realsense import RealSenseCamera, RealSenseError  # noqa: E402

from software_d405 import (COLOR_K, DEPTH_K, DEPTH_UNITS, FPS, H, HOLE, N_FRAMES, T0_MS,  # noqa: E402
                          T_DEPTH_TO_COLOR, W, Z_M, depth_units_image, record, rgb_image)

TIMEOUT_MS = 300  # how long capture() waits before deciding a recording has ended


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    return record(tmp_path_factory.mktemp("rs") / "software_d405.db3")


def play(path: Path, **kwargs) -> tuple[RealSenseCamera, list]:
    """The frames of a recording (a lost frame, None, is left out), and the camera at its end."""
    camera = RealSenseCamera(bag=path, timeout_ms=TIMEOUT_MS, **kwargs)
    frames = []
    for _ in range(4 * N_FRAMES):
        frame = camera.capture()
        if camera.exhausted:
            break
        if frame is not None:
            frames.append(frame)
    assert camera.exhausted
    return camera, frames


def colour_pixel_of(u_d: float, v_d: float) -> tuple[float, float]:
    """Where depth pixel (u_d, v_d) at Z_M lands in the colour image (pinhole, DEPTH_K → COLOR_K)."""
    fx_d, fy_d, ppx_d, ppy_d = DEPTH_K
    fx_c, fy_c, ppx_c, ppy_c = COLOR_K
    x = (u_d - ppx_d) / fx_d * Z_M + T_DEPTH_TO_COLOR[0]
    y = (v_d - ppy_d) / fy_d * Z_M + T_DEPTH_TO_COLOR[1]
    return fx_c * x / Z_M + ppx_c, fy_c * y / Z_M + ppy_c


def test_playback_gives_aligned_metric_frames(recording):
    """Every recorded frame once, in order: RGB as injected, depth in metres from the recorded
    unit and aligned to colour, K of the colour stream, stamps in seconds; then exhaustion."""
    camera, frames = play(recording)
    assert isinstance(camera, Camera)
    assert len(frames) == N_FRAMES
    assert camera.exhausted and camera.capture() is None
    assert camera.depth_scale == pytest.approx(DEPTH_UNITS)
    fx, fy, ppx, ppy = COLOR_K
    K = np.array([[fx, 0, ppx], [0, fy, ppy], [0, 0, 1]])
    np.testing.assert_allclose(camera.intrinsics, K)

    for n, frame in enumerate(frames):
        assert frame.rgb.dtype == np.uint8 and frame.rgb.shape == (H, W, 3)
        assert frame.depth.dtype == np.float32 and frame.depth.shape == (H, W)
        np.testing.assert_array_equal(frame.rgb, rgb_image(n))
        np.testing.assert_allclose(frame.K, K)
        assert frame.stamp == pytest.approx((T0_MS + n * 1000.0 / FPS) / 1000.0)
        # Depth in metres from the recorded unit (0.5 m, not 5 m), and only 0 where there is none.
        assert np.unique(frame.depth).tolist() == [0.0, pytest.approx(Z_M)]

    # Alignment reprojected depth into the colour view: the hole moved and shrank to where the
    # pinhole model puts it, and the colour border, outside the narrower depth view, has no depth.
    depth = frames[0].depth
    rows, cols = np.nonzero(depth[100:380, 200:440] == 0)
    u0, v0 = colour_pixel_of(HOLE[1].start, HOLE[0].start)
    u1, v1 = colour_pixel_of(HOLE[1].stop, HOLE[0].stop)
    assert cols.mean() + 200 == pytest.approx((u0 + u1) / 2 - 0.5, abs=1.0)
    assert rows.mean() + 100 == pytest.approx((v0 + v1) / 2 - 0.5, abs=1.0)
    assert np.ptp(cols) + 1 == pytest.approx(u1 - u0, abs=2.0)
    assert np.ptp(rows) + 1 == pytest.approx(v1 - v0, abs=2.0)
    assert not depth[:, 0].any() and not depth[:, -1].any()
    camera.stop()
    camera.stop()


def test_unaligned_depth_is_the_recorded_image_in_metres(recording):
    """Without alignment depth is the injected image times the recorded unit, zeros and all."""
    camera, frames = play(recording, align_to_color=False)
    camera.stop()
    assert len(frames) == N_FRAMES
    expected = depth_units_image().astype(np.float32) * np.float32(DEPTH_UNITS)
    for frame in frames:
        np.testing.assert_array_equal(frame.depth, expected)


def test_bgr8_recording_comes_back_as_rgb(tmp_path):
    """A recording that holds bgr8 colour only is streamed as such and handed out as RGB."""
    camera, frames = play(record(tmp_path / "bgr.db3", rs.format.bgr8))
    camera.stop()
    assert len(frames) == N_FRAMES
    for n, frame in enumerate(frames):
        np.testing.assert_array_equal(frame.rgb, rgb_image(n))


def test_clock_stamps_and_context_manager(recording):
    """A given clock stamps the frames; ``with`` starts the camera and stops it."""
    class Tick:
        def __init__(self) -> None:
            self.t = 100.0

        def now(self) -> float:
            self.t += 0.5
            return self.t

    with RealSenseCamera(bag=recording, timeout_ms=TIMEOUT_MS, clock=Tick()) as camera:
        assert camera.depth_scale == pytest.approx(DEPTH_UNITS)
        stamps = [camera.capture().stamp for _ in range(3)]
    assert stamps == [100.5, 101.0, 101.5]
    camera.stop()


def test_missing_and_unreadable_recordings_are_named(tmp_path):
    missing = tmp_path / "nowhere.db3"
    with pytest.raises(RealSenseError, match="not found: .*nowhere.db3"):
        RealSenseCamera(bag=missing).capture()
    junk = tmp_path / "junk.db3"
    junk.write_bytes(b"not a recording" * 64)
    with pytest.raises(RealSenseError, match="cannot open recording .*junk.db3") as err:
        RealSenseCamera(bag=junk).start()
    assert "\n" not in str(err.value)


def test_unavailable_resolution_lists_what_is_there(recording):
    """Asking for a mode the recording lacks fails before streaming and says what it has."""
    with pytest.raises(RealSenseError, match=r"no rgb8/bgr8 colour and z16 depth at 1280x720@30") as err:
        RealSenseCamera(bag=recording, width=1280, height=720).start()
    assert "color rgb8: 640x480@30" in str(err.value) and "depth z16: 640x480@30" in str(err.value)


def test_properties_need_a_started_camera(recording):
    camera = RealSenseCamera(bag=recording)
    with pytest.raises(RealSenseError, match="not started"):
        camera.intrinsics


def test_restart_replays_a_recording_from_its_first_frame(recording):
    """stop() then start() reopens a played-out recording at its first frame."""
    camera, frames = play(recording)
    camera.stop()
    camera.start()
    assert not camera.exhausted
    again = camera.capture()
    camera.stop()
    assert again.stamp == frames[0].stamp
    np.testing.assert_array_equal(again.rgb, frames[0].rgb)


#: real-time playback in a child process: librealsense's real-time playback thread can crash the
#: process under load (SIGSEGV, upstream: librealsense#10318), which would take the test run with it
_PLAY_IN_REAL_TIME = """
import json, sys, time
from harvest_bt.drivers.realsense import RealSenseCamera
start = time.monotonic()
camera = RealSenseCamera(bag=sys.argv[1], timeout_ms=int(sys.argv[2]), realtime_playback=True)
stamps = []
for _ in range(int(sys.argv[3])):
    frame = camera.capture()
    if camera.exhausted:
        break
    if frame is not None:
        stamps.append(frame.stamp)
elapsed, exhausted = time.monotonic() - start, camera.exhausted
camera.stop()
print(json.dumps({"elapsed": elapsed, "stamps": stamps, "exhausted": exhausted}))
"""


def test_realtime_playback_keeps_the_recorded_pace(recording):
    """Real-time playback takes as long as the recording; whatever it keeps comes in order. It runs
    in a child process; a child killed by a signal (librealsense's crash) is run once more."""
    import json

    args = [sys.executable, "-c", _PLAY_IN_REAL_TIME, str(recording), str(TIMEOUT_MS), str(4 * N_FRAMES)]
    for _ in range(2):
        child = subprocess.run(args, capture_output=True, text=True, timeout=120)
        if child.returncode >= 0:
            break
    assert child.returncode == 0, f"real-time playback exited with {child.returncode}: {child.stderr[-500:]}"
    played = json.loads(child.stdout.strip().splitlines()[-1])
    assert played["exhausted"]
    elapsed = played["elapsed"] - TIMEOUT_MS / 1000.0  # less the wait that found the end
    assert elapsed >= 0.8 * (N_FRAMES - 1) / FPS
    stamps = played["stamps"]
    assert stamps and stamps == sorted(set(stamps))
    recorded = [(T0_MS + n * 1000.0 / FPS) / 1000.0 for n in range(N_FRAMES)]
    assert all(min(abs(stamp - r) for r in recorded) < 1e-6 for stamp in stamps)


def _connected_serials() -> list[str]:
    return [d.get_info(rs.camera_info.serial_number) for d in rs.context().query_devices()]


def test_unknown_serial_is_a_one_line_error():
    """A serial that is not connected fails up front, naming it and what is connected."""
    with pytest.raises(RealSenseError, match="serial 123 .*connected: ") as err:
        RealSenseCamera(serial="123").start()
    assert "\n" not in str(err.value)


@pytest.mark.skipif(bool(_connected_serials()), reason="a RealSense device is connected")
def test_no_device_is_a_one_line_error():
    with pytest.raises(RealSenseError, match="^no RealSense device found; connected: none$"):
        RealSenseCamera().capture()


def test_module_imports_and_explains_without_pyrealsense2():
    """With pyrealsense2 unimportable the module still imports and start() says what to install."""
    script = (
        "import sys; sys.modules['pyrealsense2'] = None\n"
        "from harvest_bt.drivers.realsense import RealSenseCamera, RealSenseError\n"
        "try:\n    RealSenseCamera().start()\n"
        "except RealSenseError as err:\n    print(err)\n"
    )
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert "libusb-1.0-0" in run.stdout and "pyrealsense2" in run.stdout


#: a D405-like colour lens: the device reports Brown–Conrady with non-zero coefficients
D405_LENS = (-0.0552, 0.0651, 0.00081, -0.00049, -0.0212)


def test_the_colour_distortion_is_kept_on_every_frame_and_undone_by_eq6(tmp_path, caplog):
    from harvest_bt.method.perception import backproject

    path = record(tmp_path / "distorted.db3", n_frames=2, color_distortion=(rs.distortion.brown_conrady, D405_LENS))
    with caplog.at_level("INFO", logger="harvest_bt.drivers.realsense"):
        camera, frames = play(path)
    assert camera.distortion.model == "brown_conrady"
    np.testing.assert_allclose(camera.distortion.coeffs, D405_LENS, rtol=1e-6)
    assert all(f.distortion == camera.distortion for f in frames)
    assert "distortion brown_conrady [-0.0552, 0.0651" in caplog.text
    # eq. (6) with the frame's distortion lands where librealsense deprojects the pixel
    intr = rs.intrinsics()
    intr.width, intr.height = W, H
    intr.fx, intr.fy, intr.ppx, intr.ppy = COLOR_K
    intr.model, intr.coeffs = rs.distortion.brown_conrady, list(D405_LENS)
    for pixel in ([600.0, 30.0], [321.25, 239.75], [40.0, 450.0]):
        P = backproject(np.array(pixel), 0.5, frames[0].K, frames[0].distortion)
        np.testing.assert_allclose(P, rs.rs2_deproject_pixel_to_point(intr, pixel, 0.5), atol=2e-6)


def test_a_model_that_cannot_be_undone_is_refused_in_one_line(tmp_path):
    path = record(tmp_path / "modified.db3", n_frames=1,
                  color_distortion=(rs.distortion.modified_brown_conrady, D405_LENS))
    with pytest.raises(RealSenseError) as info:
        RealSenseCamera(bag=path, timeout_ms=TIMEOUT_MS).start()
    assert "lens distortion model 'modified_brown_conrady' cannot be undone" in str(info.value)
    assert "\n" not in str(info.value)
