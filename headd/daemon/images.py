"""The cameras on headd's own keys: each camera's JPEG on ``headd/{head}/camera/<side>`` at
``cameras.publish_hz``, and on ``@live/camera/<side>`` at the frame rate (``cameras.fps``,
made only while someone subscribes: headd web's pages, which each take the rate they
ask for of it), with the exposure and the joint angles of that frame in the sample's
attachment (docs/messages.md, headd/camera-image/1). Sinks of the cameras' one image feed
(:mod:`headd.camerafeed`), beside the ROS 2 node's: a frame due for both is encoded once.

A frame the vergence loop grabbed carries the joints the loop interpolated at its
exposure (those of its ``vergence`` sample); one the feed grabbed itself, the loop idle,
the latest state read (the head at rest, or a ``move``'s reads).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Mapping
from typing import Protocol

from headd.bus.messages import camera_image_metadata, encode
from headd.bus.service import CAMERA_TOPICS, LIVE_CAMERA_TOPICS
from headd.camerafeed import Jpegs
from headd.config import CamerasSection
from headd.drivers.clock import WALL_CLOCK, Clock, wall_time
from headd.drivers.interface import StereoFrame


class FrameJoints:
    """The joints the vergence loop had at each frame's exposure, by its exposure time,
    for the image feed's thread to find (the loop gives them a few ms after its grab)."""

    def __init__(self, keep: int = 32) -> None:
        self._keep = keep
        self._joints: OrderedDict[float, dict[str, float]] = OrderedDict()
        self._changed = threading.Condition()

    def add(self, exposure_s: float, joints: Mapping[str, float]) -> None:
        with self._changed:
            self._joints[exposure_s] = dict(joints)
            while len(self._joints) > self._keep:
                self._joints.popitem(last=False)
            self._changed.notify_all()

    def wait_for(self, exposure_s: float, timeout_s: float) -> dict[str, float] | None:
        """The joints at ``exposure_s`` once the loop has them, or None after ``timeout_s``
        (a frame the loop grabbed for no cycle: a view's confidence map, say)."""
        with self._changed:
            self._changed.wait_for(lambda: exposure_s in self._joints, timeout=timeout_s)
            return self._joints.get(exposure_s)


class Publishes(Protocol):
    """The daemon's bus (:class:`headd.bus.Bus`), as far as the images need it."""

    def publish_bytes(self, name: str, payload: bytes, attachment: bytes | None = None
                      ) -> None: ...

    def matching(self, name: str) -> bool: ...


class CameraImages:
    """The image sink of one pair of headd's camera keys (``topics``: left's, right's, as
    the bus names them). ``latest`` gives the latest state read (encoder readings);
    ``wait_s`` is how long a frame of the loop waits for the loop's joints of it."""

    def __init__(self, bus: Publishes, head: str, rate_hz: float, quality: int,
                 frame_joints: FrameJoints, latest: Callable[[], dict[str, float]],
                 wait_s: float, clock: Clock = WALL_CLOCK,
                 topics: tuple[str, str] = CAMERA_TOPICS) -> None:
        self._bus = bus
        self._topics = dict(zip(("left", "right"), topics, strict=True))
        self._clock = clock                  # the frames' times are the head's clock's
        self._head = head
        self.rate_hz = rate_hz
        self.quality = quality
        self.frame_joints = frame_joints
        self._latest = latest
        self._wait_s = wait_s

    def grabbed(self, frame: StereoFrame) -> None:
        """Nothing: only the pairs due are published."""

    def wanted(self) -> bool:
        return any(self._bus.matching(topic) for topic in self._topics.values())

    def publish(self, frame: StereoFrame, jpegs: Jpegs, by_loop: bool) -> None:
        joints = self.frame_joints.wait_for(frame.t_left, self._wait_s) if by_loop else None
        joints_from = "loop"
        if joints is None:
            joints, joints_from = self._latest(), "state"
        # One set of joints for the pair: the loop's are at the left exposure, and the
        # two exposures are a skew apart (none on the simulator).
        for side, (image, t) in frame.images().items():
            meta = camera_image_metadata(self._head, side, wall_time(t, self._clock),
                                         frame.sequence, image.shape[1], image.shape[0],
                                         joints, joints_from)
            self._bus.publish_bytes(self._topics[side], jpegs[side], encode(meta))


def camera_images(cameras: CamerasSection, bus: Publishes, head: str,
                  frame_joints: FrameJoints, latest: Callable[[], dict[str, float]],
                  clock: Clock = WALL_CLOCK) -> list[CameraImages]:
    """The sinks of headd's camera keys: ``camera/<side>`` at ``cameras.publish_hz`` (none
    when it is 0), ``@live/camera/<side>`` at ``cameras.fps``; one ``frame_joints``."""
    # The loop's joints come after its Dc, a few ms after the grab (on a slow line, after
    # a read of tens of ms): two frame periods, at most 0.2 s of the feed's own thread.
    wait_s = min(0.2, 2.0 / cameras.fps)
    live = CameraImages(bus, head, cameras.fps, cameras.jpeg_quality, frame_joints, latest,
                        wait_s, clock, LIVE_CAMERA_TOPICS)
    if cameras.publish_hz <= 0:
        return [live]
    return [CameraImages(bus, head, cameras.publish_hz, cameras.jpeg_quality, frame_joints,
                         latest, wait_s, clock), live]
