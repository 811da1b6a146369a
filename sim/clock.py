"""Simulated time. :class:`SimClock`: lockstep, ``sleep`` advances the clock instead of
waiting (one thread: the experiments' rigs). :class:`FastClock`: the wall clock's pace
with the waits leapt over (the daemon's threads, ``[sim] time = "fast"``)."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

EVENT_POLL_S = 0.005     # how often a wait on the fast clock looks at its event (wall time)


class SimClock:
    """A monotonic clock that only moves when told to (or when slept on)."""

    def __init__(self, start: float = 0.0) -> None:
        self._now = start
        self._lock = threading.Lock()

    def monotonic(self) -> float:
        with self._lock:
            return self._now

    def advance(self, seconds: float) -> float:
        if seconds < 0:
            raise ValueError(f"cannot advance time by {seconds} s")
        with self._lock:
            self._now += seconds
            return self._now

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            self.advance(seconds)

    def wait(self, event: threading.Event, timeout: float) -> bool:
        """``event`` set now, or after ``timeout`` has passed (at once)."""
        if not event.is_set():
            self.sleep(timeout)
        return event.is_set()


class FastClock:
    """Simulated time for a head whose threads share it (the daemon's): it passes as the
    wall clock does — so computing takes the time it takes — and leaps over the waiting.
    While :meth:`leaping` (a job runs) and every thread that :meth:`joined <join>` it is
    waiting on it, it jumps to the earliest of their wake-ups; a thread waiting on anything
    else (a lock, the line, a queue) holds it to the wall clock's pace, so it never
    deadlocks, only slows. With no thread joined, every wait leaps: one thread on its own
    runs as on lockstep time, with its computing on top."""

    def __init__(self) -> None:
        self._offset = 0.0                       # simulated = wall + offset
        self._cond = threading.Condition()
        self._joined: set[int] = set()
        self._waiting: dict[int, float] = {}    # thread -> its wake-up
        self._leaping = 0
        self.leapt_s = 0.0                       # simulated time leapt over, in all

    def monotonic(self) -> float:
        return time.monotonic() + self._offset

    def sleep(self, seconds: float) -> None:
        self.wait(None, seconds)

    def wait(self, event: threading.Event | None, timeout: float) -> bool:
        """Until ``event`` is set (checked every EVENT_POLL_S of the wall clock) or
        ``timeout`` seconds of simulated time have passed; whether the event is set."""
        me = threading.get_ident()
        with self._cond:
            deadline = self.monotonic() + max(0.0, timeout)
            self._waiting[me] = deadline
            try:
                while not (event is not None and event.is_set()):
                    left = deadline - self.monotonic()
                    if left <= 0:
                        break
                    if self._leap():
                        continue
                    self._cond.wait(min(left, EVENT_POLL_S))
            finally:
                del self._waiting[me]
        return event is not None and event.is_set()

    def _leap(self) -> bool:
        """With the lock held: jump to the earliest wake-up if every joined thread waits
        (and leaping is on, or nobody joined); whether it jumped."""
        if self._joined and (not self._leaping or not self._joined <= self._waiting.keys()):
            return False
        waiting = self._joined or self._waiting.keys()
        step = min(self._waiting[t] for t in waiting) - self.monotonic()
        if step <= 0:
            return False
        self._offset += step
        self.leapt_s += step
        self._cond.notify_all()
        return True

    def join(self) -> None:
        """The calling thread takes part: while it runs, time does not leap."""
        with self._cond:
            self._joined.add(threading.get_ident())

    def leave(self) -> None:
        with self._cond:
            self._joined.discard(threading.get_ident())
            self._cond.notify_all()

    @contextmanager
    def leaping(self) -> Iterator[None]:
        """Within: time leaps whenever every joined thread waits (a job runs)."""
        with self._cond:
            self._leaping += 1
            self._cond.notify_all()
        try:
            yield
        finally:
            with self._cond:
                self._leaping -= 1
