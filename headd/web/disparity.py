"""The dense disparity of the pair the page shows, as an image beside the cameras.

headd web's own work, not the daemon's: each live pair's two JPEGs (both of one frame,
by its sequence) are decoded, their dense disparity taken (:func:`headd.vision.dense.
disparity_map`, the explorer's, about 7 ms at 512x480 on a free core) and coloured
(near red, far blue: positive disparity, x_left - x_right, is nearer than the fixation;
pixels the map is not confident of are black), and the JPEG put in the hub as the kind
``disparity``. At most :data:`RATE_HZ` maps a second, on one thread of their own, one at
a time: a pair that comes while one is being made waits, replaced by any newer.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

log = logging.getLogger(__name__)

RATE_HZ = 2.0
QUALITY = 80
Put = Callable[[str, Any], None]        # the hub's put


def coloured(disparity: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, float]:
    """``disparity`` as a BGR image (a colour map over +-span px, symmetric about 0, the
    fixation), invalid pixels black; and the span [px]."""
    measured = np.abs(disparity[valid])
    span = float(max(1.0, np.percentile(measured, 98))) if measured.size else 1.0
    scaled = np.clip((disparity / span + 1.0) * 127.5, 0, 255).astype(np.uint8)
    image = cv2.applyColorMap(scaled, cv2.COLORMAP_JET)     # nearer (positive): red
    image[~valid] = 0
    return image, span


def disparity_image(left_jpeg: bytes, right_jpeg: bytes) -> tuple[bytes, dict[str, Any]]:
    """The coloured disparity of a pair of JPEGs, as a JPEG and what it shows."""
    from headd.vision.dense import disparity_map

    left, right = (cv2.imdecode(np.frombuffer(j, np.uint8), cv2.IMREAD_GRAYSCALE)
                   for j in (left_jpeg, right_jpeg))
    if left is None or right is None:
        raise ValueError("a camera's JPEG could not be decoded")
    disparity, valid = disparity_map(left, right)
    image, span = coloured(disparity, valid)
    ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, QUALITY])
    if not ok:
        raise ValueError("the disparity image could not be encoded")
    return jpeg.tobytes(), {"span_px": round(span, 2),
                            "valid": round(float(np.count_nonzero(valid)) / valid.size, 3)}


class DisparityImages:
    """The disparity of the newest pair, into ``put`` as ``disparity``, while
    ``wanted()``; :meth:`offer` takes each camera image (from Zenoh's threads)."""

    def __init__(self, put: Put, wanted: Callable[[], bool], rate_hz: float = RATE_HZ) -> None:
        self._put = put
        self._wanted = wanted
        self._period_s = 1.0 / rate_hz
        self._lock = threading.Lock()
        self._newest: dict[str, tuple[bytes, dict[str, Any]]] = {}
        self._pair: tuple[tuple[bytes, dict[str, Any]], ...] | None = None
        self._ready = threading.Event()
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._run, name="headd-web-disparity",
                                        daemon=True)
        self.made = 0

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stopping.set()
        self._ready.set()
        self._thread.join(timeout=2.0)

    def offer(self, side: str, jpeg: bytes, metadata: dict[str, Any]) -> None:
        """A camera's image; with the other side's of the same frame, the newest pair."""
        with self._lock:
            self._newest[side] = (jpeg, metadata)
            left, right = self._newest.get("left"), self._newest.get("right")
            sequence = left[1].get("sequence") if left else None
            if sequence is not None and right and right[1].get("sequence") == sequence:
                self._pair = (left, right)
                self._ready.set()

    def _run(self) -> None:
        while not self._stopping.is_set():
            self._ready.wait()
            self._ready.clear()
            with self._lock:
                pair, self._pair = self._pair, None
            if pair is None or self._stopping.is_set():
                continue
            t0 = time.monotonic()
            try:
                if not self._wanted():
                    continue
                jpeg, shown = disparity_image(pair[0][0], pair[1][0])
                meta = pair[0][1]
                self._put("disparity", (jpeg, {
                    "sequence": meta["sequence"], "stamp": meta.get("stamp"),
                    "width": meta.get("width"), "height": meta.get("height"),
                    "seconds": round(time.monotonic() - t0, 4), **shown}))
                self.made += 1
            except Exception as err:          # the images go on without it
                log.warning("the disparity image failed: %s", err)
            self._stopping.wait(max(0.0, self._period_s - (time.monotonic() - t0)))
