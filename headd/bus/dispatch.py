"""The order the daemon's commands are run in: a stop first, whatever else is queued.

Zenoh calls a queryable on the thread that reads the asker's link, one query after the
other; a command that took its time there held up every query behind it on that link (a
stop from the web server behind the pages' moves: 0.6 s behind a flood of moves,
measured). So the commands that start motion are only counted and queued there, and run in
order on a thread of their own; ``stop`` (and ``status``) run at once on Zenoh's thread.

A stop refuses what is queued and has not run. In a flood, queries sent before the stop
may still be on their way, read after it (measured: a client's 16 threads sending moves
and then paused, 398 of them run up to 0.29 s after the stop, the head sent on to the
flood's target). A flood is what fills the bound below (a client that sends its commands
one by one never has more than one in flight): a stop that comes while commands are
queued, or within ``QUIET_S`` of one refused for the bound, refuses the commands that
start motion while they keep coming, until none has come for ``QUIET_S``.

Each kind of command has at most ``MAX_IN_FLIGHT`` in flight (queued, running, or waiting
for the end of the job it started); one more is refused at once, with the reason. Zenoh
tells a queryable nothing of the session that asked (a query's ``source_info`` is the
asker's to give, and empty by default), so the bound is on the daemon's commands of a
kind, all sessions together.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

from headd.bus.messages import CommandError
from headd.drivers.turns import Turns

log = logging.getLogger(__name__)

MAX_IN_FLIGHT = 8       # of each kind: a jog's steps take over from each other, one by one
QUIET_S = 0.25          # after a stop in a flood: how long commands must have stopped coming
TURN_WAIT_S = 0.1       # the longest a stop waits for the command being dispatched


@dataclass
class Queued:
    """A command waiting for its turn: ``run`` runs it, ``refuse(reason)`` answers it with
    an error instead."""

    name: str
    run: Callable[[], None]
    refuse: Callable[[str], None]


class Stopping:
    """A stop under way: ``queued`` commands taken out of the queue; :meth:`keep` (a stop
    that stopped nothing) gives them back to run."""

    def __init__(self, queued: int) -> None:
        self.queued = queued
        self.kept = False

    def keep(self) -> None:
        self.kept = True


class Dispatcher:
    """The queue of commands, its thread, and the counts of commands in flight."""

    def __init__(self, max_in_flight: int = MAX_IN_FLIGHT, quiet_s: float = QUIET_S,
                 clock: Callable[[], float] = time.monotonic,
                 turn_wait_s: float = TURN_WAIT_S) -> None:
        self.max_in_flight = max_in_flight
        self.quiet_s = quiet_s
        self.turn_wait_s = turn_wait_s
        self._clock = clock
        self._queue: deque[Queued | None] = deque()
        self._ready = threading.Condition(threading.RLock())
        self._turn = Turns()                  # held while a command is dispatched
        self._in_flight: Counter[str] = Counter()
        self._fenced = False            # a stop came in a flood, which goes on
        self._last_arrival = float("-inf")
        self._last_overflow = float("-inf")       # a command refused for the bound
        self.refused = 0                # commands refused here: over the bound, after a stop
        self._thread = threading.Thread(target=self._work, name="headd-commands", daemon=True)
        self._thread.start()

    def admit(self, name: str) -> None:
        """Count a command that starts motion in, or raise :class:`CommandError`: too many
        of its kind in flight, or it came in the stream a stop ended."""
        with self._ready:
            now = self._clock()
            since, self._last_arrival = now - self._last_arrival, now
            if self._fenced and since < self.quiet_s:
                self.refused += 1
                raise CommandError(f"{name}: refused: a stop came in a flood of commands, "
                                   f"which goes on (the last {since * 1e3:.1f} ms before this "
                                   f"one); send it again once none has been sent for "
                                   f"{self.quiet_s:g} s")
            if self._in_flight[name] >= self.max_in_flight:
                self.refused += 1
                self._last_overflow = now
                raise CommandError(f"{name}: refused: {self._in_flight[name]} {name} "
                                   f"commands are in flight, the most the daemon takes; wait "
                                   "for their replies")
            self._fenced = False
            self._in_flight[name] += 1

    def release(self, name: str) -> None:
        """A command counted in by :meth:`admit` has been answered."""
        with self._ready:
            self._in_flight[name] -= 1

    def in_flight(self, name: str) -> int:
        return self._in_flight[name]

    def put(self, command: Queued) -> None:
        """Admit a command (:meth:`admit`, which may refuse it) and queue it, to run after
        those before it: at once, so that a stop comes either before it is admitted (and
        fences it in a flood) or after it is queued (and refuses it), never in between."""
        with self._ready:                 # re-entrant: admit takes it again
            self.admit(command.name)
            self._queue.append(command)
            self._ready.notify()

    @contextmanager
    def stopping(self) -> Iterator[Stopping]:
        """Around a stop's handler: what is queued taken out (the count given) and, unless
        the stop keeps it (:meth:`Stopping.keep`: a stop of a job that is not the daemon's
        stops nothing), refused once the handler is done; what comes after in the same
        stream refused as it comes; no command dispatched meanwhile. A command being dispatched
        (checked and made a job: no line traffic, a few milliseconds) is waited for, so
        that the stop comes after its job, not before; one still dispatched after
        ``TURN_WAIT_S`` (a bug) is not waited for."""
        with self._turn.first(timeout_s=self.turn_wait_s) as got:
            if not got:              # a handler that hangs (a bug) does not hold a stop
                log.warning("a stop went ahead of a command dispatched for over %g s",
                            self.turn_wait_s)
            with self._ready:
                waiting = [c for c in self._queue if c is not None]
                fenced_before, self._fenced = self._fenced, (
                    bool(waiting) or self._clock() - self._last_overflow < self.quiet_s)
                self._queue = deque(c for c in self._queue if c is None)
            stop = Stopping(len(waiting))
            try:
                yield stop
            finally:
                if stop.kept:
                    with self._ready:              # back, in their order, ahead of the rest
                        self._fenced = fenced_before
                        self._queue.extendleft(reversed(waiting))
                        self._ready.notify()
                else:
                    for command in waiting:
                        command.refuse(f"{command.name}: not run: a stop came after it "
                                       "reached the daemon")

    def _work(self) -> None:
        while True:
            with self._ready:
                while not self._queue:
                    self._ready.wait()
            # The turn first, then the command: a stop waiting for the turn has it before,
            # and refuses what is queued, this one too.
            with self._turn:
                with self._ready:
                    if not self._queue:
                        continue
                    command = self._queue.popleft()
                if command is None:
                    return
                try:
                    command.run()
                except Exception:               # run answers its own errors; this is a bug
                    log.exception("command %s failed", command.name)

    def close(self, timeout_s: float = 2.0) -> None:
        """Refuse what is queued, then end the thread. Safe twice."""
        with self._ready:
            waiting = [c for c in self._queue if c is not None]
            self._queue.clear()
            self._queue.append(None)
            self._ready.notify()
        for command in waiting:
            command.refuse(f"{command.name}: the daemon is stopping")
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=timeout_s)
