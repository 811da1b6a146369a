"""Injectable time: the drivers never call ``time`` directly.

A real head runs on :class:`WallClock`. The simulator provides a lockstep clock
with the same two methods, whose ``sleep`` advances simulated time, so that
every wait in a driver (homing, settling) runs deterministically under test.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import AbstractContextManager, contextmanager, nullcontext
from typing import Protocol


class Clock(Protocol):
    def monotonic(self) -> float:
        """Seconds on a monotonic time base."""

    def sleep(self, seconds: float) -> None:
        """Let ``seconds`` pass."""

    def wait(self, event: threading.Event, timeout: float) -> bool:
        """Until ``event`` is set or ``timeout`` seconds have passed; whether it is set."""


class WallClock:
    """The real monotonic clock."""

    def monotonic(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds)

    def wait(self, event: threading.Event, timeout: float) -> bool:
        return event.wait(max(0.0, timeout))


WALL_CLOCK = WallClock()


@contextmanager
def joined(clock: Clock) -> Iterator[None]:
    """The calling thread takes part in ``clock`` while within (a simulated clock shared by
    threads leaps only while all that joined it wait); other clocks have nothing to
    join."""
    join, leave = getattr(clock, "join", None), getattr(clock, "leave", None)
    if join is None or leave is None:
        yield
        return
    join()
    try:
        yield
    finally:
        leave()


def leaping(clock: Clock) -> AbstractContextManager[None]:
    """Within: a clock shared by threads may leap over their waits (a job runs)."""
    leap = getattr(clock, "leaping", None)
    return leap() if leap is not None else nullcontext()


def wall_time(monotonic_s: float, clock: Clock = WALL_CLOCK) -> float:
    """A time of ``clock`` (this machine's monotonic clock, or a head's simulated one) as
    wall-clock seconds since the epoch: as long ago as it is on that clock."""
    return time.time() - (clock.monotonic() - monotonic_s)
