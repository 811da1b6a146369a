"""Each camera's images on ROS 2: ``<side>/image_raw/compressed`` (JPEG) and
``<side>/camera_info`` at ``ros2.image_rate_hz``, stamped with the frame's capture time;
and, while anyone subscribes, every frame the loop grabs whole on ``<side>/image_raw``.

The frames are the ones the control loop grabs (:class:`TappedCamera` offers each to the
feed, which keeps the newest due); while the loop grabs none (the head idle), the feed
grabs itself, when the camera is free. Encoding runs on the feed's own thread (OpenCV
lets the GIL go), so the loop only hands a frame over. The images are those the explorer
sees: with a calibration, remapped to the head model's pinhole camera, so camera_info is
that camera (no distortion); without one, the cameras taken to be it.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from typing import Any

import cv2
import numpy as np

from headd.calibration.camera import nominal_matrix
from headd.drivers.clock import wall_time
from headd.drivers.interface import StereoCamera, StereoFrame
from headd.drivers.model import CameraSpec
from headd.ros2 import messages as msg
from headd.ros2.output import Ros2Output

log = logging.getLogger(__name__)


def image_format(image: np.ndarray) -> str:
    """image_transport's name of a JPEG of ``image``'s pixels."""
    encoding = "mono8" if image.ndim == 2 else "bgr8"
    return f"{encoding}; jpeg compressed {encoding}"


class ImageFeed:
    """The images of the frames offered, at most ``rate_hz`` pairs a second."""

    def __init__(self, output: Ros2Output, camera: CameraSpec, rate_hz: float,
                 quality: int, frame_rate_hz: float) -> None:
        self._output = output
        self._camera = camera
        self._period_s = 1.0 / rate_hz
        self._frame_s = 1.0 / frame_rate_hz
        self._offered = -math.inf           # when the loop last grabbed
        self._quality = quality
        self._next = 0.0
        self._slot: queue.Queue[StereoFrame] = queue.Queue(maxsize=1)
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self.published = 0          # pairs

    def offer(self, frame: StereoFrame) -> None:
        """From the grabbing thread: keep ``frame`` if one is due (never blocks)."""
        now, period = time.monotonic(), self._period_s
        self._offered = now
        # On a schedule, up to half a frame period early allowed: frames that come at the
        # image rate itself, each a little early or late, are each taken (a plain "one
        # period since the last" takes every other one; a quarter of the period early,
        # measured, took 23 of the 26 a second a loop grabbed).
        if now < self._next - 0.5 * min(period, self._frame_s):
            return
        self._next = self._next + period if now - self._next < period else now + period
        try:
            self._slot.get_nowait()            # an older one not yet encoded: the newer wins
        except queue.Empty:
            pass
        try:
            self._slot.put_nowait(frame)
        except queue.Full:
            pass

    def publish_raw(self, frame: StereoFrame) -> None:
        """From the control thread: ``frame`` whole on each ``image_raw`` someone
        subscribes to (every frame the loop grabs: a replay needs each). A failure is
        logged: it must not end the fixation."""
        out = self._output
        try:
            for side, image, t in (("left", frame.left, frame.t_left),
                                   ("right", frame.right, frame.t_right)):
                if out.wanted(f"{side}_raw"):
                    out.put(f"{side}_raw", msg.image(image, wall_time(t),
                                                     f"{out.prefix}{side}_optical"))
        except Exception as err:
            log.warning("publishing the whole frames failed: %s", err)

    def start(self, camera: TappedCamera) -> None:
        self._thread = threading.Thread(target=self._run, args=(camera,),
                                        name="headd-ros2-images", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stopping.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def _run(self, camera: TappedCamera) -> None:
        last = -math.inf
        while not self._stopping.is_set():
            try:
                frame: StereoFrame | None = self._slot.get(
                    timeout=0.5 * min(self._period_s, self._frame_s))
            except queue.Empty:
                frame = None
            try:
                if frame is None and self._idle_due(last):
                    frame = camera.grab_if_free()
                if frame is not None and not self._stopping.is_set():
                    self.publish(frame)
                    last = time.monotonic()
            except Exception as err:            # the images must not end the daemon
                log.warning("publishing the images failed: %s", err)
                self._stopping.wait(self._period_s)

    def _idle_due(self, last: float) -> bool:
        """Whether to grab a pair itself: the loop has grabbed none for more than a frame
        period, and the next image is due within the frame period a grab waits for."""
        now = time.monotonic()
        return (now - self._offered >= 1.5 * self._frame_s
                and now >= last + self._period_s - self._frame_s)

    def publish(self, frame: StereoFrame) -> None:
        """Both images and both camera_infos of ``frame``."""
        out, cam = self._output, self._camera
        K = nominal_matrix(cam)
        for side, image, t in (("left", frame.left, frame.t_left),
                               ("right", frame.right, frame.t_right)):
            ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, self._quality])
            if not ok:
                raise ValueError(f"the {side} image ({image.shape}) could not be encoded")
            stamp, frame_id = wall_time(t), f"{out.prefix}{side}_optical"
            out.put(f"{side}_image", msg.compressed_image(jpeg.tobytes(), image_format(image),
                                                          stamp, frame_id))
            out.put(f"{side}_camera_info", msg.camera_info(cam.width, cam.height, K,
                                                           np.zeros(5), stamp, frame_id))
        self.published += 1


class TappedCamera(StereoCamera):
    """``inner``, each frame it grabs offered to ``feed``; its grabs one at a time."""

    def __init__(self, inner: StereoCamera, feed: ImageFeed) -> None:
        self.inner = inner
        self.feed = feed
        self.backend_name = inner.backend_name
        self.paced = inner.paced      # a class attribute: __getattr__ would not forward it
        self._lock = threading.Lock()

    def open(self) -> None:
        self.inner.open()
        self.feed.start(self)

    def close(self) -> None:
        self.feed.stop()
        self.inner.close()

    def grab(self) -> StereoFrame:
        with self._lock:
            frame = self.inner.grab()
        self.feed.offer(frame)
        self.feed.publish_raw(frame)
        return frame

    def grab_if_free(self) -> StereoFrame | None:
        """A frame, unless another thread is grabbing (then None)."""
        if not self._lock.acquire(blocking=False):
            return None
        try:
            return self.inner.grab()
        finally:
            self._lock.release()

    def __getattr__(self, name: str) -> Any:
        # The rest (a calibration, the simulator's truth) is the inner camera's.
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)
