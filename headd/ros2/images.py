"""Each camera's images on ROS 2: ``<side>/image_raw/compressed`` (JPEG) and
``<side>/camera_info`` at ``ros2.image_rate_hz``, stamped with the frame's capture time;
and, while anyone subscribes, every frame the loop grabs whole on ``<side>/image_raw``.

A sink of the cameras' one image feed (:mod:`headd.camerafeed`), which hands it the
frames and their JPEGs. The images are those the explorer sees: with a calibration,
remapped to the head model's pinhole camera, so camera_info is that camera (no
distortion); without one, the cameras taken to be it.
"""

from __future__ import annotations

import logging

import numpy as np

from headd.calibration.camera import nominal_matrix
from headd.camerafeed import Jpegs
from headd.drivers.clock import WALL_CLOCK, Clock, wall_time
from headd.drivers.interface import StereoFrame
from headd.drivers.model import SIDES, CameraSpec
from headd.ros2 import messages as msg
from headd.ros2.output import Ros2Output

log = logging.getLogger(__name__)


def image_format(image: np.ndarray) -> str:
    """image_transport's name of a JPEG of ``image``'s pixels."""
    encoding = "mono8" if image.ndim == 2 else "bgr8"
    return f"{encoding}; jpeg compressed {encoding}"


class Ros2ImageSink:
    """The node's images: at most ``rate_hz`` pairs a second, JPEGs of ``quality``."""

    def __init__(self, output: Ros2Output, camera: CameraSpec, rate_hz: float,
                 quality: int, clock: Clock = WALL_CLOCK) -> None:
        self._output = output
        self._clock = clock                  # the frames' times are the head's clock's
        self._camera = camera
        self.rate_hz = rate_hz
        self.quality = quality

    def grabbed(self, frame: StereoFrame) -> None:
        """From the control thread: ``frame`` whole on each ``image_raw`` someone
        subscribes to (every frame the loop grabs: a replay needs each). A failure is
        logged: it must not end the fixation."""
        out = self._output
        try:
            for side, (image, t) in frame.images().items():
                if out.wanted(f"{side}_raw"):
                    out.put(f"{side}_raw", msg.image(image, wall_time(t, self._clock),
                                                     f"{out.prefix}{side}_optical"))
        except Exception as err:
            log.warning("publishing the whole frames failed: %s", err)

    def wanted(self) -> bool:
        out = self._output
        return any(out.wanted(f"{side}_{topic}") for side in SIDES
                   for topic in ("image", "camera_info"))

    def publish(self, frame: StereoFrame, jpegs: Jpegs, by_loop: bool) -> None:
        """Both compressed images and both camera_infos of ``frame``."""
        out, cam = self._output, self._camera
        K = nominal_matrix(cam)
        for side, (image, t) in frame.images().items():
            jpeg = jpegs[side]
            stamp, frame_id = wall_time(t, self._clock), f"{out.prefix}{side}_optical"
            out.put(f"{side}_image", msg.compressed_image(jpeg, image_format(image), stamp,
                                                          frame_id))
            out.put(f"{side}_camera_info", msg.camera_info(cam.width, cam.height, K,
                                                           np.zeros(5), stamp, frame_id))
