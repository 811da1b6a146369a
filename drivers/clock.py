"""Injectable time: the drivers never call ``time`` directly.

A real head runs on :class:`WallClock`. The simulator provides a lockstep clock
with the same two methods, whose ``sleep`` advances simulated time, so that
every wait in a driver (homing, settling) runs deterministically under test.
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    def monotonic(self) -> float:
        """Seconds on a monotonic time base."""

    def sleep(self, seconds: float) -> None:
        """Let ``seconds`` pass."""


class WallClock:
    """The real monotonic clock."""

    def monotonic(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds)


WALL_CLOCK = WallClock()


def wall_time(monotonic_s: float) -> float:
    """A time of this machine's monotonic clock as wall-clock seconds since the epoch."""
    return time.time() - (time.monotonic() - monotonic_s)
