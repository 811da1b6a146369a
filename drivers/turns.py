"""The controller's turns: one caller at a time on its line, a stop before any other.

With a plain lock a stop waiting for the line could lose it again and again to the
control thread, which takes it back between its reads and writes; here a caller that asks
with :meth:`Turns.first` is next once the caller on the line is done, everyone else
waiting until it has had its turn. So a stop waits at most for the exchange under way
(bounded by the driver's timeout). Measured on the pty simulator under 16 client threads
flooding moves, the stop's handler took 21 ms median, 43 ms max before, 14 and 47 ms
with turns: there an exchange is 2-5 ms and the stop waited mostly for the interpreter,
shared with the flood's handlers, not for the line; turns bound the wait on a slow line.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager


class Turns:
    """A re-entrant lock with a queue-jumping way in (:meth:`first`)."""

    def __init__(self) -> None:
        self._changed = threading.Condition(threading.Lock())
        self._owner: int | None = None
        self._depth = 0
        self._first_waiting = 0

    def acquire(self, first: bool = False, timeout_s: float | None = None) -> bool:
        """Take the turn (``first``: the next one); False if ``timeout_s`` passed first."""
        me = threading.get_ident()
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        with self._changed:
            if self._owner == me:
                self._depth += 1
                return True
            if first:
                self._first_waiting += 1
            try:
                while self._owner is not None or (not first and self._first_waiting):
                    left = None if deadline is None else deadline - time.monotonic()
                    if left is not None and left <= 0:
                        return False
                    self._changed.wait(left)
            finally:
                if first:
                    self._first_waiting -= 1
                    self._changed.notify_all()    # those it held back may go on
            self._owner, self._depth = me, 1
            return True

    def release(self) -> None:
        with self._changed:
            if self._owner != threading.get_ident():
                raise RuntimeError("release of turns not held by this thread")
            self._depth -= 1
            if self._depth == 0:
                self._owner = None
                self._changed.notify_all()

    def __enter__(self) -> Turns:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

    @contextmanager
    def first(self, timeout_s: float | None = None) -> Iterator[bool]:
        """The next turn, before any caller that asked without it: whether it was had
        (False: ``timeout_s`` passed first, and the body runs without it)."""
        got = self.acquire(first=True, timeout_s=timeout_s)
        try:
            yield got
        finally:
            if got:
                self.release()
