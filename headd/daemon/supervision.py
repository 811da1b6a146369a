"""The supervisor: a thread that watches the control thread's heartbeat
(:meth:`~headd.daemon.state.DaemonState.beat`). Silent for ``daemon.stall_limit_s``, the
control loop has stalled: the axes are stopped, the job it ran fails, and systemd's
watchdog is fed only while the control thread is alive."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

from headd.daemon.axes import safe_stop
from headd.daemon.state import DaemonState, Fault

log = logging.getLogger(__name__)

TICK_S = 0.05            # how often the supervisor looks


class Supervisor:
    """``publish_fault_state`` publishes the state at once (a stall is announced)."""

    def __init__(self, state: DaemonState, stall_limit_s: float,
                 publish_fault_state: Callable[[], None]) -> None:
        self._state = state
        self._limit_s = stall_limit_s
        self._publish_fault_state = publish_fault_state
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._supervise, name="headd-supervisor",
                                        daemon=True)
        self._thread.start()

    def join(self, timeout_s: float) -> None:
        if self._thread is not None:
            self._thread.join(timeout=timeout_s)

    def _supervise(self) -> None:
        state = self._state
        interval = state.notifier.watchdog_interval_s
        limit = self._limit_s
        if interval is not None and 2 * interval <= limit:
            log.warning("the service manager's watchdog (%g s) is not longer than "
                        "daemon.stall_limit_s (%g s): it will restart headd before headd "
                        "notices a stall", 2 * interval, limit)
        clock = state.clock
        next_ping = clock.monotonic()
        while True:
            now = clock.monotonic()
            wake = now + TICK_S if interval is None else min(now + TICK_S, next_ping)
            if clock.wait(state.stopping, wake - now):
                return
            try:
                now = clock.monotonic()
                self._look()
                if interval is not None and now >= next_ping:
                    if state.stalled is None:
                        state.notifier.watchdog()
                    next_ping += interval
                    if next_ping <= now:        # fell behind (a suspended process)
                        next_ping = now + interval
            except Exception:                   # keep supervising, and never leave motion
                log.exception("supervisor")
                safe_stop(state.motion)

    def _silent_s(self) -> float:
        """Seconds since the control thread last showed it is alive: its loop, its
        callbacks, and — while a job runs — the state reads the job makes (the state
        thread reads only when no job runs)."""
        state = self._state
        last = state.beat_s
        motion = state.motion
        if state.current is not None and motion is not None and motion.last_read_s is not None:
            last = max(last, motion.last_read_s)
        return state.clock.monotonic() - last

    def _look(self) -> None:
        """A stall begins, or ends."""
        state = self._state
        silent = self._silent_s()
        if state.ready.is_set() and silent > self._limit_s and state.stalled is None:
            self._on_stall(silent)
        elif silent <= self._limit_s and state.stalled is not None:
            log.warning("the control loop is alive again after %s", state.stalled.reason)
            state.stalled = None
            state.announce()

    def _on_stall(self, silent_s: float) -> None:
        state = self._state
        state.recovery_stats.stalls += 1
        state.stalled = Fault(f"control loop silent for {silent_s:.1f} s "
                              f"(limit {self._limit_s:g} s); axes stopped")
        job = state.current
        state.stalled_job = job.id if job is not None else None
        log.error("%s", state.stalled.reason)
        state.cancel.set()
        if state.motion is not None and state.motion.is_open:
            safe_stop(state.motion)
        state.announce()
        self._publish_fault_state()
