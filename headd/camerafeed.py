"""The cameras' images for whoever publishes them (the ROS 2 node's compressed images,
headd's own ``camera/<side>`` keys): one feed around the cameras, whatever takes them.

:class:`TappedCamera` wraps the cameras: the control loop's grab hands its frame to the
:class:`ImageFeed`, which keeps the newest one due for some sink (each sink has its own
rate) and, on a thread of its own, encodes the JPEGs (OpenCV lets the GIL go) and gives
them to the sinks it was due for; so the loop only hands a frame over. While the loop
grabs nothing (the head idle, or moving under a ``move``), the feed grabs itself, when the
camera is free. The images are those the explorer sees: with a calibration, remapped to
the head model's pinhole camera.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections.abc import Sequence
from typing import Protocol

import cv2
import numpy as np

from headd.drivers.interface import StereoCamera, StereoFrame, WrappedStereoCamera

log = logging.getLogger(__name__)

Jpegs = dict[str, bytes]          # each camera's JPEG, by side (StereoFrame.images)


class ImageSink(Protocol):
    """One consumer of the feed: ``rate_hz`` pairs a second at most, JPEGs of
    ``quality``."""

    rate_hz: float
    quality: int

    def grabbed(self, frame: StereoFrame) -> None:
        """On the grabbing thread, every frame the loop grabs (must not block)."""

    def wanted(self) -> bool:
        """Whether anyone subscribes to what it publishes: a pair is encoded (and grabbed
        while the loop is idle) only for a sink someone wants."""

    def publish(self, frame: StereoFrame, jpegs: Jpegs, by_loop: bool) -> None:
        """On the feed's thread: ``frame``'s JPEGs; ``by_loop``: the control loop grabbed
        it (else the feed did, the loop idle)."""


def encode_jpeg(image: np.ndarray, quality: int) -> bytes:
    ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ValueError(f"an image ({image.shape}) could not be encoded as JPEG")
    return jpeg.tobytes()


class _Schedule:
    """When a sink's next pair is due, on a schedule of its period."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.next = 0.0

    def due(self, now: float, early_s: float) -> bool:
        return now >= self.next - early_s

    def take(self, now: float) -> None:
        period = self.period_s
        self.next = self.next + period if now - self.next < period else now + period


class ImageFeed:
    """The images of the frames offered (or grabbed while the loop is idle), to each of
    ``sinks`` at its own rate."""

    def __init__(self, sinks: Sequence[ImageSink], frame_rate_hz: float) -> None:
        if not sinks:
            raise ValueError("an image feed needs at least one sink")
        self.sinks = list(sinks)
        self._schedules = [_Schedule(1.0 / s.rate_hz) for s in self.sinks]
        self._frame_s = 1.0 / frame_rate_hz
        # How early each sink takes a frame of the loop's (on a schedule, up to half a
        # frame period early: frames that come at the image rate itself, each a little
        # early or late, are each taken; a plain "one period since the last" takes every
        # other one, a quarter of the period early, measured, took 23 of the 26 a second
        # a loop grabbed), and one the feed grabs itself (a frame period ahead at most).
        self._early_s = [0.5 * min(s.period_s, self._frame_s) for s in self._schedules]
        self._ahead_s = [self._frame_s] * len(self._schedules)
        self._lock = threading.Lock()               # the schedules: two threads take
        self._offered = -math.inf                   # when the loop last grabbed
        self._slot: queue.Queue[tuple[StereoFrame, frozenset[int]]] = queue.Queue(maxsize=1)
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self.published = 0          # pairs encoded

    def offer(self, frame: StereoFrame) -> None:
        """From the grabbing thread: each sink's ``grabbed``, and ``frame`` kept for the
        sinks it is due for (never blocks)."""
        for sink in self.sinks:
            sink.grabbed(frame)
        now = time.monotonic()
        self._offered = now
        due = self._take_due(now, self._early_s)
        if not due:
            return
        try:
            _, older = self._slot.get_nowait()     # not yet encoded: the newer frame wins
            due |= older
        except queue.Empty:
            pass
        try:
            self._slot.put_nowait((frame, due))
        except queue.Full:
            pass

    def _take_due(self, now: float, early_s: list[float]) -> frozenset[int]:
        """The sinks due at ``now`` (each up to its ``early_s`` early) that someone wants,
        their schedules taken."""
        with self._lock:
            due = frozenset(i for i, s in enumerate(self._schedules)
                            if s.due(now, early_s[i]) and self.sinks[i].wanted())
            for i in due:
                self._schedules[i].take(now)
        return due

    def start(self, camera: TappedCamera) -> None:
        self._thread = threading.Thread(target=self._run, args=(camera,),
                                        name="headd-images", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stopping.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def _run(self, camera: TappedCamera) -> None:
        wait_s = 0.5 * min([self._frame_s, *(s.period_s for s in self._schedules)])
        while not self._stopping.is_set():
            try:
                frame, due = self._slot.get(timeout=wait_s)
                by_loop = True
            except queue.Empty:
                frame, due, by_loop = None, frozenset(), False
            try:
                if frame is None and self._idle_due():
                    frame = camera.grab_if_free()
                    if frame is not None:
                        # Grabbed a frame period ahead at most: the sinks due within it.
                        due = self._take_due(time.monotonic(), self._ahead_s)
                if frame is not None and due and not self._stopping.is_set():
                    self.publish(frame, due, by_loop)
            except Exception as err:            # the images must not end the daemon
                log.warning("publishing the images failed: %s", err)
                self._stopping.wait(wait_s)

    def _idle_due(self) -> bool:
        """Whether to grab a pair itself: the loop has grabbed none for more than a frame
        period, and a sink's next pair is due within the frame period a grab waits for."""
        now = time.monotonic()
        if now - self._offered < 1.5 * self._frame_s:
            return False
        with self._lock:
            return any(s.due(now, self._frame_s) and sink.wanted()
                       for s, sink in zip(self._schedules, self.sinks, strict=True))

    def publish(self, frame: StereoFrame, due: frozenset[int], by_loop: bool) -> None:
        """``frame`` encoded (once per quality) and given to the sinks ``due``; one sink's
        failure is logged and does not keep the pair from the others."""
        encoded: dict[int, Jpegs] = {}
        for i in sorted(due):
            sink = self.sinks[i]
            if sink.quality not in encoded:
                encoded[sink.quality] = {side: encode_jpeg(image, sink.quality)
                                         for side, (image, _) in frame.images().items()}
            try:
                sink.publish(frame, encoded[sink.quality], by_loop)
            except Exception as err:
                log.warning("publishing the images to %s failed: %s", type(sink).__name__, err)
        self.published += 1


class TappedCamera(WrappedStereoCamera):
    """``raw``, each frame it grabs offered to ``feed``; its grabs one at a time."""

    def __init__(self, raw: StereoCamera, feed: ImageFeed) -> None:
        super().__init__(raw)
        self.feed = feed
        self._lock = threading.Lock()

    def open(self) -> None:
        self.raw.open()
        self.feed.start(self)

    def close(self) -> None:
        self.feed.stop()
        self.raw.close()

    def grab(self) -> StereoFrame:
        with self._lock:
            frame = self.raw.grab()
        self.feed.offer(frame)
        return frame

    def grab_if_free(self) -> StereoFrame | None:
        """A frame, unless another thread is grabbing (then None)."""
        if not self._lock.acquire(blocking=False):
            return None
        try:
            return self.raw.grab()
        finally:
            self._lock.release()


def tap(cameras: StereoCamera | None, sinks: Sequence[ImageSink], frame_rate_hz: float
        ) -> StereoCamera | None:
    """``cameras`` tapped for ``sinks`` (one feed for all of them), or as they were when
    there are no cameras or no sinks."""
    if cameras is None or not sinks:
        return cameras
    return TappedCamera(cameras, ImageFeed(sinks, frame_rate_hz))
