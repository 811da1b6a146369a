"""The pair's skew checked where every camera backend passes: the real V4L2 camera on
video files whose right side is late on some frames (a capture factory that takes time
of the injected clock in its grab), pairs stamped by their camera whose left side is
late, and make_cameras composing the check."""

from __future__ import annotations

import logging
from typing import Any

import cv2
import numpy as np
import pytest

from headd.backends import make_cameras, make_motion
from headd.calibration.camera import CalibratedStereoCamera
from headd.calibration.file import write_calibration
from headd.config import parse_config
from headd.drivers.errors import NotAvailableError
from headd.drivers.interface import StereoCamera, StereoFrame
from headd.drivers.v4l2 import V4l2StereoCamera
from headd.sim.backend import SimStereoCamera
from headd.sim.clock import SimClock
from headd.skew import MAX_DROPS_IN_A_ROW, SkewLimitedCamera, pair_report
from tests.headd.calibration.test_camera import calibration

W, H, FRAMES = 32, 24, 12
PERIOD_S = 0.04
LIMIT_S = 0.02


def _video(path, base: int) -> str:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), 25.0, (W, H))
    for i in range(FRAMES):
        writer.write(np.full((H, W, 3), base + 15 * i, np.uint8))
    writer.release()
    return str(path)


class DelayedCapture:
    """A video file whose grab takes ``delays_s[n]`` of ``clock`` on its n-th grab (from
    1), ``every_s`` on the others: a camera that delivers late."""

    def __init__(self, path: str, clock: SimClock, every_s: float,
                 delays_s: dict[int, float]) -> None:
        self.capture = cv2.VideoCapture(path)
        self.clock, self.every_s, self.delays_s = clock, every_s, delays_s
        self.grabs = 0

    def grab(self) -> bool:
        self.grabs += 1
        self.clock.advance(self.delays_s.get(self.grabs, self.every_s))
        return self.capture.grab()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.capture, name)


def _delayed_pair(tmp_path, right_late_s: dict[int, float], every_s: float = 0.005):
    """The V4L2 camera on two videos, the right one ``every_s`` after the left, and by
    ``right_late_s[n]`` on its n-th grab; its captures, by side."""
    clock = SimClock()
    left, right = _video(tmp_path / "left.avi", 10), _video(tmp_path / "right.avi", 20)
    captures: dict[str, DelayedCapture] = {}

    def factory(path: str) -> DelayedCapture:
        side = "left" if path == left else "right"
        # The left grab waits for the next frame: the pairs a frame period apart.
        captures[side] = DelayedCapture(path, clock, *((PERIOD_S, {}) if side == "left"
                                                       else (every_s, right_late_s)))
        return captures[side]

    return V4l2StereoCamera(left, right, width=W, height=H, clock=clock,
                            capture_factory=factory), captures


def test_pairs_over_the_limit_are_dropped_and_counted_and_the_others_pass(tmp_path, caplog):
    raw, captures = _delayed_pair(tmp_path, {2: 0.030, 5: 0.021, 6: 0.019})
    with caplog.at_level(logging.WARNING, logger="headd.skew"):
        with SkewLimitedCamera(raw, LIMIT_S) as cams:
            frames = [cams.grab() for _ in range(6)]
            report = pair_report(cams)
    # Pairs 2 and 5 dropped; 6, just under the limit, passes; each grab takes the next.
    assert [f.sequence for f in frames] == [1, 3, 4, 6, 7, 8]
    assert [round(f.right.mean()) for f in frames] == pytest.approx(
        [20 + 15 * (s - 1) for s in (1, 3, 4, 6, 7, 8)], abs=3)
    assert all(abs(f.skew_s) <= LIMIT_S for f in frames)
    assert captures["right"].grabs == 8
    assert (cams.passed, cams.dropped) == (6, 2)
    assert report["pairs"] == 6 and report["dropped"] == 2
    assert report["skew_s"] == pytest.approx(0.005) and report["max_skew_s"] == LIMIT_S
    assert report["backend"] == "v4l2" and set(report["controls"]) == {"left", "right"}
    [line] = [r.getMessage() for r in caplog.records]     # the first drop, not every one
    assert line.startswith("pair 2 dropped: its images are 30.0 ms apart, over "
                           "cameras.max_skew_s = 20 ms")


def test_a_camera_late_on_every_pair_is_an_error_naming_the_skew_and_the_key(tmp_path):
    raw, captures = _delayed_pair(tmp_path, {}, every_s=0.035)
    with SkewLimitedCamera(raw, LIMIT_S) as cams:
        with pytest.raises(NotAvailableError, match=rf"last {MAX_DROPS_IN_A_ROW} pairs were "
                           r"each further apart than cameras.max_skew_s = 20 ms \(the last "
                           r"by 35.0 ms\)"):
            cams.grab()
        assert captures["right"].grabs == MAX_DROPS_IN_A_ROW     # bounded
        assert cams.dropped == MAX_DROPS_IN_A_ROW and cams.passed == 0
        assert cams.last_skew_s == pytest.approx(0.035)


def test_every_backend_passes_the_check_calibrated_or_not(tmp_path):
    v4l2 = parse_config({"motion": {"backend": "trc", "port": "/dev/null"},
                         "cameras": {"backend": "v4l2", "left": "/dev/video0",
                                     "right": "/dev/video2", "fps": 30.0, "gain": 7,
                                     "auto_exposure": False, "exposure": 200}})
    cams = make_cameras(v4l2, make_motion(v4l2))       # made, not opened
    assert isinstance(cams, SkewLimitedCamera) and isinstance(cams.raw, V4l2StereoCamera)
    assert cams.max_skew_s == pytest.approx(1 / 30.0)      # the default: a frame period
    assert (cams.raw.controls.gain, cams.raw.controls.exposure) == (7, 200)
    assert cams.raw.controls.auto_exposure is False and cams.raw.controls.white_balance is None
    sim = parse_config({"cameras": {"max_skew_s": 0.005}})
    motion = make_motion(sim)
    cams = make_cameras(sim, motion, calibrated=False)
    assert isinstance(cams, SkewLimitedCamera) and isinstance(cams.raw, SimStereoCamera)
    assert cams.max_skew_s == 0.005 and cams.paced == cams.raw.paced
    path = tmp_path / "cal.toml"
    write_calibration(path, calibration())
    calibrated = make_cameras(parse_config({"calibration": {"file": str(path)}}), motion)
    assert isinstance(calibrated, CalibratedStereoCamera)
    assert isinstance(calibrated.raw, SkewLimitedCamera)
    assert pair_report(calibrated)["pairs"] == 0       # through the calibration's wrapper


class StampedPairs(StereoCamera):
    """Pairs stamped with the given (left, right) capture times, in turn: a camera with
    stamps of its own (the simulator's exposures, a bag's), where either side can lag."""

    backend_name = "stamped"

    def __init__(self, times: list[tuple[float, float]]) -> None:
        self.times = iter(times)
        self.image = np.zeros((H, W), np.uint8)
        self.sequence = 0

    def open(self) -> None:
        pass

    def grab(self) -> StereoFrame:
        t_left, t_right = next(self.times)
        self.sequence += 1
        return StereoFrame(self.image, self.image, t_left, t_right, self.sequence)

    def close(self) -> None:
        pass


def test_a_late_left_image_is_dropped_as_a_late_right_one_is():
    # Pair 1: left 30 ms after right; 2: left 19 ms late; 3: right 30 ms late; 4: right 19.
    raw = StampedPairs([(1.030, 1.0), (2.019, 2.0), (3.0, 3.030), (4.0, 4.019)])
    with SkewLimitedCamera(raw, LIMIT_S) as cams:
        frames = [cams.grab(), cams.grab()]
    assert [f.sequence for f in frames] == [2, 4]
    assert [f.skew_s for f in frames] == pytest.approx([-0.019, 0.019])
    assert (cams.passed, cams.dropped) == (2, 2)
