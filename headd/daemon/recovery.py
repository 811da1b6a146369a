"""Faults and their recovery, on the control thread between jobs.

A lost or silent serial link, a controller that refuses even a state query, answers an
exchange late or reports impossible positions, or one that lost its homing: axes stopped
where they can be, a fault state published, the link reopened with backoff and checked,
a stop that came meanwhile sent first, the head re-homed. While idle, the link is checked
about once a second (``MotionController.verify``).
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Callable

from headd.config import DaemonSection
from headd.daemon.axes import home, safe_stop
from headd.daemon.mode import Mode
from headd.daemon.state import DaemonState, Fault
from headd.drivers.errors import (
    HeadError,
    ImplausibleStateError,
    NotAvailableError,
    RefusedQueryError,
    StaleReplyError,
    is_link_error,
)
from headd.drivers.interface import MotionController
from headd.explorer import Cancelled

log = logging.getLogger(__name__)


LINK_CHECK_S = 1.0       # while idle, the link is checked this often


def fault_reason(err: HeadError) -> str:
    """The ``fault.reason`` of a fault that ``err`` (a link error) shows: its cause."""
    if isinstance(err, RefusedQueryError):
        return f"the controller refuses every request: {err.refusal}"
    if isinstance(err, ImplausibleStateError):
        return f"the controller reports impossible positions: {err.message}"
    if isinstance(err, StaleReplyError):
        return f"the controller's replies do not fit the requests: {err.message}"
    if isinstance(err, NotAvailableError):
        return str(err)
    return f"the controller does not answer: {err}"


class Recovery:
    """The control thread's side of faults: is one there, and put it right."""

    def __init__(self, state: DaemonState, settings: DaemonSection,
                 publish_fault_state: Callable[[], None]) -> None:
        self._state = state
        self._settings = settings
        self._publish_fault_state = publish_fault_state
        self.durations: deque[float] = deque(maxlen=1000)    # of each recovery [s]
        self._resets_seen = 0
        self._link_checked_s = 0.0               # monotonic time of the last idle check

    @property
    def _motion(self) -> MotionController:
        motion = self._state.motion
        assert motion is not None
        return motion

    def resets_known(self) -> None:
        """The controller's resets so far are no fault (at start, before serving)."""
        motion = self._state.motion
        self._resets_seen = motion.resets_detected if motion else 0

    def needed(self) -> bool:
        return (self._state.link_suspect is not None
                or self._motion.resets_detected != self._resets_seen)

    def recover(self) -> None:
        """Find out what is wrong and put it right: reopen a lost or untrustworthy link
        (with backoff) and re-home a controller that lost its homing. Returns when the
        head serves again, or the daemon is stopping."""
        state, motion = self._state, self._motion
        t0 = self._state.clock.monotonic()
        suspect, state.link_suspect = state.link_suspect, None
        # A stop sent before the fault must not cancel the re-homing that ends it; one
        # the controller has not taken yet must.
        state.cancel.clear()
        if state.stop_pending.is_set():
            state.cancel.set()
        link_lost, reason = self._diagnose(suspect)
        homing_lost = motion.resets_detected != self._resets_seen
        if not link_lost and not homing_lost:
            state.recovery_stats.transient_errors += 1
            log.info("the controller answers again after: %s", suspect)
            self.send_pending_stop()
            return
        if link_lost:
            state.recovery_stats.link_faults += 1
        else:
            reason = "the controller lost its homing (was it reset?)"
            state.recovery_stats.homing_lost += 1
        log.error("fault: %s; stopping the axes and recovering", reason)
        state.fault = Fault(reason)
        state.set_mode(Mode.FAULT)
        self._publish_fault_state()
        safe_stop(motion)                    # where it can: a silent controller may listen
        self._retry(link_lost, t0)
        if state.stopping.is_set():
            return
        self._recovered(reason, t0)

    def _diagnose(self, suspect: str | None) -> tuple[bool, str]:
        """Whether the link is lost (or untrustworthy), and why: one bad exchange passes
        the check, the link itself does not."""
        if suspect is None:
            return False, ""
        try:
            self._check_controller()
        except HeadError as err:
            # A controller that refuses one command (a drive busy) has its link.
            return is_link_error(err), fault_reason(err)
        return False, ""

    def _retry(self, link_lost: bool, t0: float) -> None:
        """Attempts to serve again, with backoff, until one succeeds, a stop ends the
        re-homing, or the daemon stops."""
        state, motion = self._state, self._motion
        fault = state.fault
        assert fault is not None
        delay = self._settings.reconnect_initial_s
        while not state.stopping.is_set():
            state.beat()
            try:
                self._restore(link_lost, t0)
                return
            except Cancelled:
                safe_stop(motion)            # a homing already started must not go on
                if state.stopping.is_set():
                    return
                # A stop is obeyed even here; the link is back, homing waits for a home.
                log.warning("re-homing stopped by a stop command: the head is not homed")
                state.recovery_stats.rehoming_stopped += 1
                return
            except HeadError as err:
                fault.attempts += 1
                link_lost = is_link_error(err) or not motion.is_open
                log.warning("recovery attempt %d failed: %s; next in %.2g s",
                            fault.attempts, err, delay)
                state.set_mode(Mode.FAULT, announce=True)     # the attempt count changed
                if motion.is_open:
                    safe_stop(motion)
                self._wait_alive(delay)
                delay = min(2 * delay, self._settings.reconnect_max_s)

    def _recovered(self, reason: str, t0: float) -> None:
        state, motion = self._state, self._motion
        self.send_pending_stop()             # one that came while the last attempt ran
        self._resets_seen = motion.resets_detected
        took = self._state.clock.monotonic() - t0
        self.durations.append(took)
        state.recovery_stats.recovered(took)
        log.warning("recovered from %r in %.2f s", reason, took)
        state.fault = None
        state.set_mode(Mode.IDLE)

    def _restore(self, link_lost: bool, t0: float) -> None:
        """One attempt to serve again: the link reopened, a stop sent during the fault
        sent first, the link checked, motion activated, the head re-homed if it must."""
        state, motion = self._state, self._motion
        if link_lost:
            motion.reconnect()               # stops whatever moves, once it answers
            log.warning("serial link reopened after %.2f s",
                        self._state.clock.monotonic() - t0)
        if state.stop_pending.is_set():
            motion.stop()                    # before anything else goes to the axes
            state.stop_pending.clear()
        self._check_controller()
        motion.activate()
        if motion.needs_homing:
            state.set_mode(Mode.HOMING)
            home(state)
            state.recovery_stats.rehomed += 1

    def _check_controller(self) -> None:
        """What a suspect link must pass to be trusted again: the driver's check of the
        link, which a lagging or refusing controller cannot pass, and a plausible state."""
        self._motion.verify()
        self._motion.read_state()

    def check_link(self) -> None:
        """About once a second while idle, the driver's check of the link: the state reads
        alone cannot tell a controller an exchange behind (each gets a reply of the same
        form), and a refusal or a lost line shows here first when nothing else is sent."""
        now = self._state.clock.monotonic()
        if now - self._link_checked_s < LINK_CHECK_S or self._state.motion is None:
            return
        self._link_checked_s = now
        try:
            self._state.motion.verify()
        except HeadError as err:
            log.warning("link check failed: %s", err)
            if is_link_error(err):
                self._state.suspect(err)

    def send_pending_stop(self) -> None:
        """A stop the controller could not take when it came: now that it answers."""
        state = self._state
        if not state.stop_pending.is_set():
            return
        try:
            self._motion.stop()
            state.stop_pending.clear()
        except HeadError as err:             # still pending: the next recovery sends it
            log.error("could not send the stop that waited for the link: %s", err)
            if is_link_error(err):
                state.suspect(err)

    def _wait_alive(self, seconds: float) -> None:
        """Wait on the control thread (unless stopping), showing it is alive: a backoff
        is no stall."""
        state = self._state
        end = state.clock.monotonic() + seconds
        while (left := end - state.clock.monotonic()) > 0 and not state.stopping.is_set():
            state.beat()
            state.clock.wait(state.stopping, min(0.1, left))
