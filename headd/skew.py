"""The pair's skew, checked where every camera backend's pairs pass (composed in
:func:`headd.backends.make_cameras`, around the raw cameras, so calibrated or not).

A pair whose two capture times lie further apart than ``cameras.max_skew_s`` shows the
scene at two moments — while the head moves, from two sets of angles — and the
disparity measured on it is off by the motion between them. Such a pair is dropped and
counted and the next one taken; after :data:`MAX_DROPS_IN_A_ROW` such pairs in a row
the grab fails (:class:`NotAvailableError` naming the skew and the key), because a
camera that lags the other for good is a fault to report, not to wait out.

The default limit is one frame period at ``cameras.fps``. Two free-running cameras that
each deliver every frame are at most a period apart — by their phase, which drifts
slowly, and stays for minutes: a lower limit would drop every pair of a session whose
phase is above it, each next pair as far apart as the last. A pair further apart than a
period has lost a frame on one side (a USB stall, a reset, a camera whose exposure time
lowered its rate). Synchronised cameras take a small limit that catches a lost sync.
"""

from __future__ import annotations

import logging
from typing import Any

from headd.drivers.errors import NotAvailableError, NotConfiguredError
from headd.drivers.interface import StereoCamera, StereoFrame, WrappedStereoCamera

log = logging.getLogger(__name__)

MAX_DROPS_IN_A_ROW = 10          # at 25 fps, 0.4 s of pairs none of which is usable
KEY = "cameras.max_skew_s"


class SkewLimitedCamera(WrappedStereoCamera):
    """``raw``'s pairs whose |skew| is at most ``max_skew_s``; the others dropped and
    counted (``dropped``), ``passed`` those given on, ``last_skew_s`` the skew of the
    last pair ``raw`` delivered (dropped or not)."""

    def __init__(self, raw: StereoCamera, max_skew_s: float) -> None:
        if not max_skew_s > 0:
            raise NotConfiguredError(f"{KEY} = {max_skew_s!r}: it must be above 0 s")
        super().__init__(raw)
        self.max_skew_s = max_skew_s
        self.passed = 0
        self.dropped = 0
        self.last_skew_s: float | None = None

    def grab(self) -> StereoFrame:
        for _ in range(MAX_DROPS_IN_A_ROW):
            frame = self.raw.grab()
            self.last_skew_s = skew = frame.skew_s
            if abs(skew) <= self.max_skew_s:
                self.passed += 1
                return frame
            self.dropped += 1
            if _worth_a_line(self.dropped):
                log.warning("pair %d dropped: its images are %.1f ms apart, over %s = %g "
                            "ms (%d dropped so far)", frame.sequence, skew * 1e3, KEY,
                            self.max_skew_s * 1e3, self.dropped)
        raise NotAvailableError(
            f"the {self.backend_name} cameras' last {MAX_DROPS_IN_A_ROW} pairs were each "
            f"further apart than {KEY} = {self.max_skew_s * 1e3:g} ms (the last by "
            f"{skew * 1e3:.1f} ms): one camera lags the other (does each deliver "
            f"cameras.fps, on a USB bus of its own?)")

    def pair_report(self) -> dict[str, Any]:
        """The pairs and the controls as ``status`` shows them (docs/messages.md)."""
        controls = getattr(self.raw, "control_report", None)
        return {"backend": self.backend_name, "pairs": self.passed, "dropped": self.dropped,
                "skew_s": None if self.last_skew_s is None else round(self.last_skew_s, 6),
                "max_skew_s": self.max_skew_s,
                "controls": controls() if controls is not None else None}


def _worth_a_line(dropped: int) -> bool:
    """The 1st, 10th, 100th ... drop: the log says it, and cannot be flooded."""
    return dropped == 10 ** (len(str(dropped)) - 1)


def last_skew_s(cameras: StereoCamera | None) -> float | None:
    """The skew of the last pair ``cameras`` delivered, if they check it; else None."""
    skew = getattr(cameras, "last_skew_s", None)
    return None if skew is None else round(skew, 6)


def pair_report(cameras: StereoCamera | None) -> dict[str, Any] | None:
    """:meth:`SkewLimitedCamera.pair_report` of ``cameras`` (through any wrapper around
    them), or None without cameras that check their skew."""
    report = getattr(cameras, "pair_report", None)
    return report() if report is not None else None
