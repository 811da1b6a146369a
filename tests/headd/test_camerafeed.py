"""The cameras' one image feed (headd.camerafeed): a pair is encoded, and grabbed while
the loop is idle, only for a sink someone wants; the loop's frames reach it when it is."""

from __future__ import annotations

import threading
import time

import numpy as np

from headd.camerafeed import tap
from headd.drivers.interface import StereoCamera, StereoFrame

FPS = 50.0


class CountingCameras(StereoCamera):
    """A free-running pair at FPS that counts its grabs."""

    backend_name = "counting"

    def __init__(self) -> None:
        self.grabs = 0
        self._lock = threading.Lock()

    def open(self) -> None:
        pass

    def close(self) -> None:
        pass

    def grab(self) -> StereoFrame:
        time.sleep(1.0 / FPS)
        with self._lock:
            self.grabs += 1
            n = self.grabs
        image = np.full((48, 64), n % 256, np.uint8)
        t = time.monotonic()
        return StereoFrame(image, image, t, t, n)


class Sink:
    rate_hz = 20.0
    quality = 80

    def __init__(self, wanted: bool) -> None:
        self.is_wanted = wanted
        self.published: list[tuple[int, bool]] = []

    def grabbed(self, frame: StereoFrame) -> None:
        pass

    def wanted(self) -> bool:
        return self.is_wanted

    def publish(self, frame: StereoFrame, jpegs: dict, by_loop: bool) -> None:
        assert set(jpegs) == {"left", "right"}
        self.published.append((frame.sequence, by_loop))


def run_for(seconds: float, sink: Sink, loop_grabs: bool) -> CountingCameras:
    raw = CountingCameras()
    cameras = tap(raw, [sink], FPS)
    cameras.open()
    try:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if loop_grabs:
                cameras.grab()
            else:
                time.sleep(0.01)
    finally:
        cameras.close()
    return raw


def test_nobody_wanting_the_images_costs_no_encoding_and_no_grab_of_the_feeds_own():
    sink = Sink(wanted=False)
    idle = run_for(0.6, sink, loop_grabs=False)
    assert idle.grabs == 0 and sink.published == []
    run_for(0.3, sink, loop_grabs=True)
    assert sink.published == []


def test_a_wanted_sink_gets_the_loops_frames_and_the_feeds_own_while_it_is_idle():
    sink = Sink(wanted=True)
    idle = run_for(0.6, sink, loop_grabs=False)
    assert idle.grabs >= 3 and sink.published and not any(by for _, by in sink.published)
    sink = Sink(wanted=True)
    run_for(0.6, sink, loop_grabs=True)
    assert len(sink.published) >= 3 and all(by for _, by in sink.published)
