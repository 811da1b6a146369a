"""Jobs: what a command asks of the head, run one at a time on the control thread.

A command (on a Zenoh thread) submits a job, refused with the reason while the daemon is
stopping, recovering, stalled or busy; the control thread runs it. A job that fails stops
the axes; the end of every exploration is announced on ``depth/map``; the command's
Future is answered only once the daemon is free again.
"""

from __future__ import annotations

import itertools
import logging
import queue
import threading
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any

from headd.bus.messages import CommandError
from headd.daemon.axes import safe_stop
from headd.daemon.mode import JOB_MODES, Mode
from headd.daemon.state import DaemonState
from headd.drivers.errors import HeadError, is_link_error
from headd.explorer import Cancelled, FixationFailed

log = logging.getLogger(__name__)

STALLED = "the control loop stalled during it; the axes were stopped"


@dataclass
class Job:
    id: int
    kind: str
    run: Callable[[], Any]
    future: Future = field(default_factory=Future)


class Jobs:
    """The queue of jobs (at most one) and the running of each. ``new_job`` is called as a
    job starts; ``announce_map(status, outcome=..., job_id=...)`` as an exploration ends."""

    def __init__(self, state: DaemonState, *, new_job: Callable[[], None],
                 announce_map: Callable[..., None]) -> None:
        self._state = state
        self._new_job = new_job
        self._announce_map = announce_map
        self._queue: queue.Queue[Job] = queue.Queue()
        self._ids = itertools.count(1)
        self._lock = threading.Lock()

    def empty(self) -> bool:
        """Nothing queued (the running job, ``state.current``, is no longer queued)."""
        return self._queue.empty()

    def submit(self, kind: str, run: Callable[[], Any]) -> Job:
        """Queue a job, or refuse it with the reason (from a Zenoh thread)."""
        state = self._state
        with self._lock:
            if state.stopping.is_set():
                raise CommandError(f"{kind}: the daemon is stopping")
            if state.fault is not None:
                raise CommandError(f"{kind}: the daemon is recovering from a fault "
                                   f"({state.fault.reason}); try again when it is idle")
            if state.stalled is not None:
                raise CommandError(f"{kind}: the control loop is stalled "
                                   f"({state.stalled.reason})")
            if state.current is not None or not self._queue.empty():
                busy = state.current.kind if state.current else "a queued job"
                raise CommandError(f"{kind}: busy ({busy}); send stop first")
            job = Job(next(self._ids), kind, run)
            # A stop from now on concerns this job: clear the last one's here, not when
            # the job starts, or a stop sent in between would be lost.
            state.cancel.clear()
            self._queue.put(job)
            state.current = job
            return job

    def next(self, timeout_s: float) -> Job | None:
        """The job to run, waiting up to ``timeout_s`` for one; None if none came."""
        try:
            return self._queue.get(timeout=timeout_s)
        except queue.Empty:
            return None

    def run(self, job: Job) -> None:
        """Run ``job`` on the control thread, then answer its Future."""
        state = self._state
        state.set_mode(JOB_MODES[job.kind])
        self._new_job()
        ending, reason = "done", ""
        result: Any = None
        failure: CommandError | None = None
        try:
            result, ending, reason, failure = self._attempt(job)
        finally:
            if job.kind == "explore":
                # Every end of an exploration is announced, so that a client waiting for
                # it stops waiting.
                outcome = (result.outcome if ending == "done" and result is not None
                           else f"{ending}: {reason}")
                self._announce_map(ending, outcome=outcome, job_id=job.id)
            with self._lock:
                state.current = None
            state.set_mode(Mode.IDLE)
        # Answered only now that the daemon is free: a client that sends its next command
        # the moment it has the reply must not find the daemon still busy with this one.
        if failure is not None:
            job.future.set_exception(failure)
        else:
            job.future.set_result(result)

    def _attempt(self, job: Job) -> tuple[Any, str, str, CommandError | None]:
        """The job run: (its result, how it ended, why, the error for its command)."""
        state = self._state
        try:
            if state.cancel.is_set() or state.stopping.is_set():
                raise Cancelled("stopped before it started")
            result = job.run()
            if state.stalled_job == job.id:
                raise Cancelled(STALLED)
            return result, "done", "", None
        except Exception as err:
            ending = "stopped" if isinstance(err, Cancelled) else "failed"
            reason = str(err)
            if state.stalled_job == job.id:
                reason = STALLED
            if not isinstance(err, (Cancelled, FixationFailed, HeadError)):
                log.exception("%s failed", job.kind)    # a bug: say so, and stop anyway
                reason = f"internal error: {err}"
            elif isinstance(err, HeadError):
                log.error("%s failed: %s", job.kind, err)
            safe_stop(state.motion)    # never leave the motors moving after a failure
            cause = err if isinstance(err, HeadError) else err.__cause__
            if cause is not None and is_link_error(cause):
                state.suspect(cause)
            return None, ending, reason, CommandError(f"{job.kind}: {reason}")

    def drain(self) -> None:
        """As the daemon stops: nothing queued is left hanging."""
        while True:
            try:
                job = self._queue.get_nowait()
            except queue.Empty:
                break
            job.future.set_exception(CommandError(f"{job.kind}: the daemon is stopping"))
