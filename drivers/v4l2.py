"""Two V4L2 cameras through OpenCV, grabbed as a pair.

Each side is a ``cv2.VideoCapture`` on ``CAP_V4L2``, by device path or a stable
``/dev/v4l/by-id/...`` link. The pixel format is set before the size (a UVC
camera offers sizes per format), then the frame rate, and a buffer of one frame
so a grab is the newest frame, not a stale one; then the controls asked (exposure,
gain, white balance: :mod:`headd.drivers.v4l2_controls`), each read back. A pair is
two ``grab()`` calls back to back, then the two ``retrieve()`` (the decoding) — so
the two exposures are as close as the cameras allow; each side's timestamp is the
injected clock's time when its grab returned, and the skew is their difference. A
side whose device stops delivering (unplugged, reset) is reopened once per grab, its
controls set again (a camera plugged back in has its own values again); if it cannot
be, the error says so and the next grab tries again.

The capture factory is injectable: the tests run this same code on video files.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

from headd.drivers.clock import WALL_CLOCK, Clock
from headd.drivers.errors import NotAvailableError, NotConfiguredError
from headd.drivers.interface import StereoCamera, StereoFrame
from headd.drivers.model import SIDES
from headd.drivers.v4l2_controls import CameraControls, ControlReading, apply_controls

log = logging.getLogger(__name__)



def open_v4l2(path: str) -> Any:
    """The production capture: OpenCV's V4L2 backend on ``path``."""
    return cv2.VideoCapture(path, cv2.CAP_V4L2)


class V4l2StereoCamera(StereoCamera):
    backend_name = "v4l2"

    def __init__(self, left: str, right: str, *, width: int, height: int,
                 fourcc: str = "MJPG", fps: float = 25.0, colour: bool = False,
                 controls: CameraControls | None = None, clock: Clock = WALL_CLOCK,
                 capture_factory: Callable[[str], Any] = open_v4l2) -> None:
        if len(fourcc) != 4:
            raise NotConfiguredError(f"fourcc {fourcc!r} is not four characters")
        self.paths = {"left": left, "right": right}
        if not right:
            raise NotConfiguredError("no right camera: a head's one camera is its right one")
        # A head with one camera (a UniSight's) has no left path.
        self.sides = tuple(side for side in SIDES if self.paths[side])
        self.width = width
        self.height = height
        self.fourcc = fourcc
        self.fps = fps
        self.colour = colour
        self.controls = controls or CameraControls()
        # Each side's controls as asked and as read back at its last opening.
        self.control_readings: dict[str, dict[str, ControlReading]] = {}
        self.clock = clock
        self.capture_factory = capture_factory
        self.reopens = 0
        self._captures: dict[str, Any] = {}
        self._sequence = 0
        self._open = False

    def open(self) -> None:
        if self._open:
            return
        try:
            for side in self.sides:
                self._captures[side] = self._open_side(side)
        except BaseException:
            self._release_all()
            raise
        self._open = True

    def close(self) -> None:
        self._open = False
        self._release_all()

    def _release_all(self) -> None:
        for side in list(self._captures):
            self._release(side)

    def _release(self, side: str) -> None:
        cap = self._captures.pop(side, None)
        if cap is not None:
            try:
                cap.release()
            except cv2.error as err:
                log.warning("releasing the %s camera: %s", side, err)

    def _describe(self, side: str) -> str:
        path = self.paths[side]
        real = os.path.realpath(path)
        return f"{side} camera {path}" + (f" (-> {real})" if real != path else "")

    def _open_side(self, side: str) -> Any:
        path = self.paths[side]
        if not os.path.exists(path):
            raise NotAvailableError(f"{self._describe(side)}: no such device (unplugged? "
                                    "see ls -l /dev/v4l/by-id/)")
        cap = self.capture_factory(path)
        if not cap.isOpened():
            cap.release()
            raise NotAvailableError(f"{self._describe(side)} cannot be opened for capture: "
                                    "busy (another program has it?) or not a capture device")
        # The format first: the sizes a UVC camera offers depend on it.
        cap.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter.fourcc(*self.fourcc))
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.width)
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.height)
        cap.set(cv2.CAP_PROP_FPS, self.fps)
        cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)
        size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        if size != (self.width, self.height):
            cap.release()
            raise NotConfiguredError(f"{self._describe(side)} delivers {size[0]}x{size[1]} in "
                                     f"{self.fourcc}, not the configured {self.width}x"
                                     f"{self.height} ([camera] width, height)")
        got = _fourcc_text(cap.get(cv2.CAP_PROP_FOURCC))
        if got.strip("\0 ") and got != self.fourcc:
            log.warning("%s gives pixel format %r, not %r", self._describe(side), got,
                        self.fourcc)
        # After the rate: a camera limits the exposure time by the frame interval.
        self.control_readings[side] = apply_controls(cap, self.controls, self._describe(side))
        return cap

    def control_report(self) -> dict[str, dict[str, dict[str, Any]]]:
        """Each side's controls, as asked and as kept (JSON): what ``status`` shows."""
        return {side: {name: r.to_json() for name, r in readings.items()}
                for side, readings in self.control_readings.items()}

    def _grab_side(self, side: str) -> float:
        """Grab one frame (reopening the device once if it stopped); its time."""
        cap = self._captures.get(side)
        if cap is not None and cap.grab():
            return self.clock.monotonic()
        self._release(side)
        self.reopens += 1
        log.warning("%s stopped delivering frames; reopening", self._describe(side))
        self._captures[side] = cap = self._open_side(side)
        if not cap.grab():
            self._release(side)
            raise NotAvailableError(f"{self._describe(side)} delivers no frames (busy, or "
                                    "unplugged?)")
        return self.clock.monotonic()

    def grab(self) -> StereoFrame:
        if not self._open:
            raise NotConfiguredError("v4l2 cameras are not open")
        # Both grabs back to back, the decoding after: the exposures as close as can be.
        times = {side: self._grab_side(side) for side in self.sides}
        images: dict[str, np.ndarray] = {}
        for side in self.sides:
            ok, image = self._captures[side].retrieve()
            if not ok or image is None:
                self._release(side)
                raise NotAvailableError(f"{self._describe(side)}: the grabbed frame could not "
                                        "be decoded")
            if not self.colour and image.ndim == 3:
                image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
            images[side] = image
        self._sequence += 1
        return StereoFrame(images.get("left"), images["right"],
                           times.get("left", times["right"]), times["right"],
                           self._sequence)


def _fourcc_text(value: float) -> str:
    code = int(value)
    return "".join(chr((code >> 8 * i) & 0xFF) for i in range(4))
