"""The V4L2 stereo camera: its code path on video files the tests write with
cv2.VideoWriter (the capture factory is injected), and on real devices when
HEADD_TEST_V4L2=/dev/videoA,/dev/videoB names two."""

from __future__ import annotations

import itertools
import os

import cv2
import numpy as np
import pytest

from headd.drivers.errors import NotAvailableError, NotConfiguredError
from headd.drivers.v4l2 import V4l2StereoCamera

W, H, FRAMES = 64, 48, 5
REAL = os.environ.get("HEADD_TEST_V4L2", "")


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
