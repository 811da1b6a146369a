"""The controller's turns: one caller at a time on its line, a stop before any other.

A plain lock lets a waiting stop lose the line again and again to the control thread,
which takes it back between its reads before the stop's thread is scheduled (measured
under a flood of moves: a stop's transaction 13-88 ms behind, where one exchange is 2
ms). Here a caller that asks with :meth:`Turns.first` is next once the caller on the line
is done: everyone else waits until it has had its turn.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager


class Turns:
    """A re-entrant lock with a queue-jumping way in (:meth:`first`)."""

    def __init__(self) -> None:
        self._changed = threading.Condition(threading.Lock())
        self._owner: int | None = None
        self._depth = 0
        self._first_waiting = 0

    def acquire(self, first: bool = False) -> None:
        me = threading.get_ident()
        with self._changed:
            if self._owner == me:
                self._depth += 1
                return
            if first:
                self._first_waiting += 1
            try:
                while self._owner is not None or (not first and self._first_waiting):
                    self._changed.wait()
            finally:
                if first:
                    self._first_waiting -= 1
            self._owner, self._depth = me, 1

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
    def first(self) -> Iterator[None]:
        """The next turn, before any caller that asked without it."""
        self.acquire(first=True)
        try:
            yield
        finally:
            self.release()
