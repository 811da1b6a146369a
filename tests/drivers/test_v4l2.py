"""The V4L2 stereo camera: its code path on video files the tests write with
cv2.VideoWriter (the capture factory is injected; for the controls, behind the UVC
cameras of tests/drivers/uvc.py), and on real devices when HEADD_TEST_V4L2=/dev/videoA,
/dev/videoB names two."""

from __future__ import annotations

import itertools
import logging
import os
from collections.abc import Callable, Iterator
from typing import Any

import cv2
import numpy as np
import pytest

from headd.drivers.errors import NotAvailableError, NotConfiguredError
from headd.drivers.v4l2 import V4l2StereoCamera, open_v4l2
from headd.drivers.v4l2_controls import CONTROLS, CameraControls, apply_controls
from tests.drivers.uvc import (
    MANUAL_EXPOSURE,
    UvcDevice,
    UvcFileCapture,
    camera_without_white_balance,
    full_camera,
)

W, H, FRAMES = 64, 48, 5
REAL = os.environ.get("HEADD_TEST_V4L2", "")
REAL_SIZE = (640, 480)


def _write_video(path, base: int, frames: int = FRAMES) -> str:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), 25.0, (W, H))
    assert writer.isOpened()
    for i in range(frames):
        writer.write(np.full((H, W, 3), base + 40 * i, np.uint8))
    writer.release()
    return str(path)


@pytest.fixture
def videos(tmp_path) -> tuple[str, str]:
    return _write_video(tmp_path / "left.avi", 10), _write_video(tmp_path / "right.avi", 30)


def open_file(path: str) -> cv2.VideoCapture:
    return cv2.VideoCapture(path)


def _camera(left: str, right: str, **kw) -> V4l2StereoCamera:
    kw.setdefault("capture_factory", open_file)
    return V4l2StereoCamera(left, right, width=kw.pop("width", W), height=kw.pop("height", H),
                            **kw)


class RecordingCapture:
    """A real capture whose calls are written to a shared log."""

    def __init__(self, name: str, capture: cv2.VideoCapture, log: list) -> None:
        self.name, self.capture, self.log = name, capture, log

    def __getattr__(self, method):
        def call(*args):
            self.log.append((self.name, method, *args))
            return getattr(self.capture, method)(*args)
        return call


def test_pairs_with_both_timestamps(videos):
    with _camera(*videos) as cams:
        frames = [cams.grab() for _ in range(3)]
    for i, frame in enumerate(frames):
        assert frame.sequence == i + 1
        assert frame.left.shape == (H, W) and frame.left.dtype == np.uint8
        assert frame.left.mean() == pytest.approx(10 + 40 * i, abs=3)
        assert frame.right.mean() == pytest.approx(30 + 40 * i, abs=3)
        assert frame.t_right >= frame.t_left
        assert frame.skew_s == frame.t_right - frame.t_left
    assert frames[0].t_right <= frames[1].t_left <= frames[2].t_left


def test_a_head_of_one_camera_opens_and_grabs_only_its_right_one(videos):
    """A UniSight's one camera: the right device alone; frames with no left image, the
    left time the right's (no skew)."""
    log: list = []
    with _camera("", videos[1], capture_factory=lambda path: RecordingCapture(
            path, open_file(path), log)) as cams:
        assert cams.sides == ("right",)
        frames = [cams.grab() for _ in range(2)]
    assert {entry[0] for entry in log} == {videos[1]}
    for i, frame in enumerate(frames):
        assert frame.left is None and frame.skew_s == 0.0
        assert list(frame.images()) == ["right"]
        assert frame.right.mean() == pytest.approx(30 + 40 * i, abs=3)
    with pytest.raises(NotConfiguredError, match="no right camera"):
        _camera(videos[0], "")


def test_colour_frames_on_request(videos):
    with _camera(*videos, colour=True) as cams:
        assert cams.grab().left.shape == (H, W, 3)


def test_format_before_size_and_both_grabs_before_decoding(videos):
    log: list = []
    paths = dict(zip(videos, ("left", "right"), strict=True))
    cams = _camera(*videos, capture_factory=lambda p: RecordingCapture(paths[p], open_file(p),
                                                                       log))
    cams.open()
    sets = [(name, args[0], args[1]) for name, method, *args in log if method == "set"]
    for side in ("left", "right"):
        props = [prop for name, prop, _ in sets if name == side]
        assert props == [cv2.CAP_PROP_FOURCC, cv2.CAP_PROP_FRAME_WIDTH,
                         cv2.CAP_PROP_FRAME_HEIGHT, cv2.CAP_PROP_FPS, cv2.CAP_PROP_BUFFERSIZE]
        assert (side, cv2.CAP_PROP_BUFFERSIZE, 1) in sets
        assert (side, cv2.CAP_PROP_FOURCC, cv2.VideoWriter.fourcc(*"MJPG")) in sets
    del log[:]
    cams.grab()
    assert [(name, method) for name, method, *_ in log] == [
        ("left", "grab"), ("right", "grab"), ("left", "retrieve"), ("right", "retrieve")]
    cams.close()
    assert [(name, method) for name, method, *_ in log[-2:]] == [("left", "release"),
                                                                ("right", "release")]


def test_a_side_that_stops_delivering_is_reopened(videos):
    with _camera(*videos) as cams:
        for _ in range(FRAMES):
            cams.grab()
        assert cams.reopens == 0
        frame = cams.grab()             # both streams have ended: each side reopened
        assert cams.reopens == 2
        assert frame.left.mean() == pytest.approx(10, abs=3)     # from the start again
        assert frame.sequence == FRAMES + 1


def test_a_device_that_disappears_is_named_and_taken_back(videos, tmp_path):
    left, right = videos
    with _camera(left, right) as cams:
        for _ in range(FRAMES):
            cams.grab()
        os.unlink(left)
        with pytest.raises(NotAvailableError, match=f"left camera {left}: no such device"):
            cams.grab()
        _write_video(left, 10)            # plugged back in
        assert cams.grab().left.mean() == pytest.approx(10, abs=3)


def test_a_missing_device_at_open_is_named_and_nothing_left_open(videos, tmp_path):
    log: list = []
    missing = str(tmp_path / "video9")
    cams = _camera(videos[0], missing,
                   capture_factory=lambda p: RecordingCapture(p, open_file(p), log))
    with pytest.raises(NotAvailableError, match=f"right camera {missing}: no such device"):
        cams.open()
    assert (videos[0], "release") in [(name, method) for name, method, *_ in log]
    with pytest.raises(NotConfiguredError, match="not open"):
        cams.grab()


def test_a_device_that_cannot_be_opened_says_busy_or_not_a_camera(videos, tmp_path):
    not_a_camera = tmp_path / "notes.txt"
    not_a_camera.write_text("not a video")
    with pytest.raises(NotAvailableError, match="left camera .*notes.txt cannot be opened for "
                       "capture: busy .* or not a capture device"):
        _camera(str(not_a_camera), videos[1]).open()


def test_a_size_the_device_does_not_deliver_is_refused(videos):
    with pytest.raises(NotConfiguredError, match=f"delivers {W}x{H} in MJPG, not the "
                       "configured 32x24"):
        _camera(*videos, width=32, height=24).open()


@pytest.mark.skipif(not REAL, reason="real V4L2 cameras: set HEADD_TEST_V4L2=/dev/videoA,"
                    "/dev/videoB (640x480 MJPG)")
def test_real_devices_deliver_timestamped_pairs():
    left, right = REAL.split(",")
    with V4l2StereoCamera(left, right, width=640, height=480, fourcc="MJPG", fps=30.0) as cams:
        frames = [cams.grab() for _ in range(10)]
    for a, b in itertools.pairwise(frames):
        assert b.t_left > a.t_left and b.sequence == a.sequence + 1
    for f in frames:
        assert f.left.shape == (480, 640) and f.right.shape == (480, 640)
        assert abs(f.skew_s) < 1.0


@pytest.mark.skipif(not REAL, reason="real V4L2 cameras: set HEADD_TEST_V4L2=/dev/videoA,"
                    "/dev/videoB")
def test_real_device_busy_is_a_clear_error():
    left, right = REAL.split(",")
    with V4l2StereoCamera(left, right, width=640, height=480) as first:
        first.grab()
        with pytest.raises(NotAvailableError, match="busy"):
            with V4l2StereoCamera(left, right, width=640, height=480) as second:
                second.grab()


# ---- the controls ----------------------------------------------------------------------------
ASKED = CameraControls(auto_exposure=False, exposure=100, gain=400, auto_white_balance=False,
                       white_balance=4600)


class Pair:
    """Two cameras to open, as paths and the capture factory that opens them, and their
    size: video files behind UVC controls, or the real devices."""

    def __init__(self, paths: tuple[str, str], factory: Callable[[str], Any],
                 size: tuple[int, int], devices: dict[str, UvcDevice] | None = None) -> None:
        self.paths, self.factory, self.size, self.devices = paths, factory, size, devices

    def camera(self, controls: CameraControls) -> V4l2StereoCamera:
        return V4l2StereoCamera(*self.paths, width=self.size[0], height=self.size[1],
                                fourcc="MJPG", fps=25.0 if self.devices else 30.0,
                                controls=controls, capture_factory=self.factory)


def _file_pair(videos) -> Pair:
    devices = {videos[0]: full_camera(), videos[1]: camera_without_white_balance()}
    return Pair(videos, lambda path: UvcFileCapture(path, devices[path]), (W, H), devices)


@pytest.fixture(params=["files", pytest.param("devices", marks=pytest.mark.skipif(
    not REAL, reason="real V4L2 cameras: set HEADD_TEST_V4L2=/dev/videoA,/dev/videoB"))])
def pair(request, videos) -> Iterator[Pair]:
    if request.param == "files":
        yield _file_pair(videos)
        return
    paths = tuple(REAL.split(","))
    # The real cameras get their own values back afterwards (automatic modes first).
    own = {path: _read_controls(path) for path in paths}
    yield Pair(paths, open_v4l2, REAL_SIZE)
    for path, controls in own.items():
        _read_controls(path, controls)


def _read_controls(path: str, controls: CameraControls | None = None) -> CameraControls:
    """A real camera's controls (after setting ``controls`` if given)."""
    capture = open_v4l2(path)
    try:
        readings = apply_controls(capture, controls or CameraControls(), path)
    finally:
        capture.release()
    return CameraControls(**{name: r.kept for name, r in readings.items()})


def _warnings(caplog) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]


def test_controls_are_set_alike_on_both_cameras_and_each_read_back(pair, caplog):
    """Whatever each camera does with a value, the report says what it holds, and a value
    it did not keep as asked is a warning naming the camera, the control, asked and kept."""
    with caplog.at_level(logging.WARNING, logger="headd.drivers.v4l2_controls"):
        with pair.camera(ASKED) as cams:
            cams.grab()
            report = cams.control_report()
    warnings = _warnings(caplog)
    for side, path in zip(("left", "right"), pair.paths, strict=True):
        assert list(report[side]) == [c.name for c in CONTROLS]
        capture = pair.factory(path)        # closed: what the device holds now, read anew
        try:
            for control in CONTROLS:
                reading, asked = report[side][control.name], getattr(ASKED, control.name)
                value = capture.get(control.prop)
                holds = None if value == -1 else control.from_device(round(value))
                assert reading == {"asked": asked, "kept": holds}
                said = [w for w in warnings if w.startswith(f"{side} camera {path}")
                        and f": {control.name} asked" in w]
                if holds == asked:
                    assert said == []
                else:
                    kept = "none" if holds is None else str(holds).lower()
                    assert len(said) == 1 and f"asked {str(asked).lower()}, kept {kept}" in said[0]
        finally:
            capture.release()


def test_a_camera_clamps_refuses_or_lacks_a_control_and_says_what_it_kept(videos, caplog):
    pair = _file_pair(videos)
    left, right = (pair.devices[p] for p in videos)
    with caplog.at_level(logging.WARNING, logger="headd.drivers.v4l2_controls"):
        with pair.camera(ASKED) as cams:
            report = cams.control_report()
    kept = {side: {name: r["kept"] for name, r in report[side].items()} for side in report}
    assert kept["left"] == {"auto_exposure": False, "exposure": 100, "gain": 255,
                            "auto_white_balance": False, "white_balance": 4600}
    assert kept["right"] == {"auto_exposure": False, "exposure": 100, "gain": 32,
                             "auto_white_balance": None, "white_balance": None}
    # The exposure time was taken because manual exposure (menu item 1) came first.
    assert left.value(cv2.CAP_PROP_AUTO_EXPOSURE) == MANUAL_EXPOSURE
    assert right.value(cv2.CAP_PROP_EXPOSURE) == 100
    assert sorted(_warnings(caplog)) == sorted([
        f"left camera {videos[0]}: gain asked 400, kept 255",
        f"right camera {videos[1]}: gain asked 400, kept 32 (refused)",
        f"right camera {videos[1]}: auto_white_balance asked false, kept none (the camera "
        "has no such control)",
        f"right camera {videos[1]}: white_balance asked 4600, kept none (the camera has no "
        "such control)"])


def test_controls_left_out_leave_each_camera_its_own(videos, caplog):
    pair = _file_pair(videos)
    with caplog.at_level(logging.WARNING):
        with pair.camera(CameraControls()) as cams:
            report = cams.control_report()
    assert all(d.sets == [] for d in pair.devices.values())
    assert report["left"]["exposure"] == {"asked": None, "kept": 250}
    assert report["right"]["gain"] == {"asked": None, "kept": 32}
    assert report["right"]["white_balance"] == {"asked": None, "kept": None}
    assert _warnings(caplog) == []


def test_the_controls_are_set_again_when_a_camera_is_reopened(videos):
    pair = _file_pair(videos)
    with pair.camera(ASKED) as cams:
        for _ in range(FRAMES):
            cams.grab()
        for device in pair.devices.values():
            device.power_cycle()              # replugged: the camera's own values again
            assert device.value(cv2.CAP_PROP_EXPOSURE) != ASKED.exposure
        cams.grab()                           # the streams ended: both sides reopened
        assert cams.reopens == 2
        for device in pair.devices.values():
            assert device.value(cv2.CAP_PROP_EXPOSURE) == ASKED.exposure
        assert cams.control_report()["left"]["white_balance"]["kept"] == 4600
