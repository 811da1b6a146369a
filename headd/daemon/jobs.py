"""Jobs: what a command asks of the head, run one at a time on the control thread.

A command (on a Zenoh thread) submits a job, refused with the reason while the daemon is
stopping, recovering, stalled or busy; the control thread runs it. A job that fails stops
the axes; the end of every exploration is announced on ``depth/map``; the command's
Future is answered only once the daemon is free again.

A job submitted with ``supersede`` takes over from a queued or running job of its own kind
instead of being refused as busy (a ``move`` after a ``move``: a jog key while the last
step runs): the older one ends at its next check, without stopping the axes, and the
newer one is next, sending them on from where they are.
"""

from __future__ import annotations

import itertools
import logging
import queue
import threading
from collections.abc import Callable
from typing import Any

from headd.bus.messages import CommandError
from headd.daemon.axes import safe_stop
from headd.daemon.mode import JOB_MODES, Mode
from headd.daemon.state import DaemonState, Job
from headd.drivers.errors import HeadError, is_link_error
from headd.explorer import Cancelled, FixationFailed

log = logging.getLogger(__name__)

STALLED = "the control loop stalled during it; the axes were stopped"


class Replan(Exception):
    """The job a new one was planned to take over from is no longer the one to take over
    from (it ended meanwhile): plan the new one again."""


class Superseded(Exception):
    """The job was taken over by a newer one of its kind: it ends with the axes still
    moving, for that one to retarget them."""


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
        self._running: Job | None = None     # on the control thread, from start to end
        self.last_id = 0                      # the newest job's (0: none yet)

    def empty(self) -> bool:
        """Nothing queued (the running job, ``state.current``, is no longer queued)."""
        return self._queue.empty()

    def supersedable(self, kind: str) -> Job | None:
        """The job a new ``kind`` job submitted with ``supersede`` would take over from: the
        newest job, queued or running, if it is of that kind."""
        current = self._state.current
        return current if current is not None and current.kind == kind else None

    def submit(self, kind: str, run: Callable[[], Any], *, supersede: bool = False,
               planned_from: Job | None = None,
               targets: dict[str, float] | None = None) -> Job:
        """Queue a job, or refuse it with the reason (from a Zenoh thread). ``supersede``:
        take over from a queued or running job of the same kind rather than refuse it as
        busy; ``planned_from``, the job it was planned to take over from (None: none),
        which must still be that job, else :class:`Replan`. A stop in progress is never
        taken over from."""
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
            older = self.supersedable(kind) if supersede else None
            if supersede and older is not planned_from:
                raise Replan(kind)
            if older is None and (state.current is not None or not self._queue.empty()):
                busy = state.current.kind if state.current else "a queued job"
                raise CommandError(f"{kind}: busy ({busy}); send stop first")
            if older is not None and state.cancel.is_set():
                raise CommandError(f"{kind}: a stop is in progress ({older.kind} job "
                                   f"{older.id} is ending); send it again once stopped")
            job = Job(next(self._ids), kind, run, targets=dict(targets or {}),
                      faults_before=state.recovery_stats.faults)
            self.last_id = job.id
            if older is not None:
                older.superseded_by = job
            else:
                # A stop from now on concerns this job: clear the last one's here, not when
                # the job starts, or a stop sent in between would be lost. (One taking over
                # finds it clear: a stop in progress refuses it above.)
                state.cancel.clear()
            self._queue.put(job)
            state.current = job
            return job

    def cancel(self, job_id: int | None) -> bool:
        """Cancel the job queued or running, or only job ``job_id`` if it is that one;
        whether it was (with ``job_id`` None, always). Under the lock a job is submitted
        with: no job submitted meanwhile finds the cancel meant for another."""
        with self._lock:
            current = self._state.current
            if job_id is not None and (current is None or current.id != job_id):
                return False
            self._state.cancel.set()
            return True

    def next(self, timeout_s: float) -> Job | None:
        """The job to run, waiting up to ``timeout_s`` for one; None if none came."""
        try:
            return self._queue.get(timeout=timeout_s)
        except queue.Empty:
            return None

    def check_superseded(self) -> None:
        """Raise :class:`Superseded` once a newer job has taken over from the running one
        (its waits call this, as they check for a stop)."""
        job = self._running
        if job is not None and job.superseded_by is not None:
            raise Superseded(f"superseded by {job.kind} job {job.superseded_by.id}")

    def run(self, job: Job) -> None:
        """Run ``job`` on the control thread, then answer its Future."""
        state = self._state
        state.set_mode(JOB_MODES[job.kind])
        self._new_job()
        self._running = job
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
                took = f" in {result.seconds:.1f} s" if ending == "done" and result else ""
                log.info("exploration (job %d) %s%s", job.id,
                         outcome if ending == "done" else f"ended, {outcome}", took)
            self._running = None
            with self._lock:
                successor = job.superseded_by
                if successor is not None and ending in ("stopped", "failed"):
                    # What ended this job (a stop, a fault) ends the one queued to follow.
                    successor.abandoned = (f"{job.kind} job {job.id}, which it took over "
                                           f"from, {ending}: {reason}")
                # A job that took over from this one is queued: the daemon is not idle.
                idle = state.current is job
                if idle:
                    state.current = None
            if idle:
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
            if job.abandoned is not None:
                raise Cancelled(f"not started: {job.abandoned}")
            if state.recovery_stats.faults != job.faults_before:
                # Queued behind a job during which the daemon faulted and recovered: what
                # it was sent for is no longer known to hold.
                raise Cancelled("not started: a fault came after it was sent")
            self.check_superseded()
            result = job.run()
            if state.stalled_job == job.id:
                raise Cancelled(STALLED)
            return result, "done", "", None
        except Superseded as err:
            # Not stopped: the job that took over is next, and sends the axes on at once
            # (it stops them itself if it cannot start).
            return None, "superseded", str(err), CommandError(f"{job.kind}: {err}")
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
