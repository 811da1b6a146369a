"""``headd run``: the daemon (docs/design.md).

It starts in a fixed order — config (already validated), bus, motion controller,
cameras, and only then the first motion (homing), so that a daemon that cannot serve has
not moved the head — and stops in reverse in ``finally``, the axes stopped first.
Commands arrive on Zenoh threads and become jobs for the one control thread; ``stop``
acts at once.

Faults: a lost or silent serial link, a controller that refuses even a state query,
answers an exchange late or reports impossible positions, or one that lost its homing, is
handled on the control thread between jobs — axes stopped where they can be, a fault state
published, the link reopened with backoff and checked, the head re-homed. While idle, the
control thread checks the link about once a second (``MotionController.verify``). A
supervisor thread watches the control thread: silent for ``daemon.stall_limit_s`` it stops
the axes, and it feeds systemd's watchdog only while the control thread is alive.
"""

from __future__ import annotations

import itertools
import logging
import queue
import re
from collections import deque
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any

from headd.drivers.clock import WALL_CLOCK
from headd.drivers.errors import (HeadError, ImplausibleStateError, NotAvailableError,
                            RefusedQueryError, StaleReplyError, is_link_error)
from headd.drivers.interface import MotionController, StereoCamera
from headd.bus import Bus, BusError, BusSettings
from headd.config import Config, ConfigError, read_secret
from headd.control import LoopCycle, saccade
from headd.depth import DepthMap, vergence_sigma_mm
from headd.explorer import (Cancelled, DepthPoint, Explorer, ExploreResult, ExploreSettings,
                            FixationFailed)
from headd.backends import make_cameras, make_motion
from headd.systemd import Notifier
from headd.bus.messages import (CommandError, depth_map_message, depth_point_message,
                            state_message, validate_empty, validate_explore, validate_fixate,
                            vergence_message)
from headd.drivers.kinematics import direction_of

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


def bus_failure(err: BusError, config: Config) -> str:
    """One line for a bus that could not be opened: the endpoint, the reason, and the
    key to change."""
    z = config.zenoh
    # Zenoh's own words, after "cannot open a Zenoh session on <endpoints>: ", less the
    # places in its source.
    said = re.sub(r"\s+at /\S+?\.rs:\d+\.?", "", str(err).split(": ", 1)[-1])
    os_error = re.search(r"([A-Za-z][A-Za-z ]*[a-z]) \(os error \d+\)", said)
    reason = os_error.group(1).lower() if os_error else said.rstrip(".")
    for key, endpoints in (("zenoh.listen", z.listen), ("zenoh.connect", z.connect)):
        for endpoint in endpoints:
            address = re.split(r"[?#]", endpoint.partition("/")[2], maxsplit=1)[0]
            if address in said:
                verb = "listen on" if key == "zenoh.listen" else "connect to"
                hint = " (another headd, or another program, has it)" if "in use" in reason else ""
                return f"cannot {verb} {endpoint}: {reason}{hint}; change {key} in {config.source}"
    where = ", ".join((*z.listen, *z.connect)) or "no endpoint"
    return (f"cannot open the Zenoh bus on {where}: {reason}; check zenoh.listen and "
            f"zenoh.connect in {config.source}")


@dataclass
class Fault:
    """What the daemon is recovering from."""

    reason: str
    since: float = field(default_factory=time.time)       # epoch seconds
    attempts: int = 0                                      # failed attempts to recover

    def to_json(self) -> dict[str, Any]:
        return {"reason": self.reason, "since": round(self.since, 3), "attempts": self.attempts}


@dataclass
class Job:
    id: int
    kind: str
    run: Callable[[], Any]
    future: Future = field(default_factory=Future)


class Daemon:
    """``motion`` and ``cameras``, when given, are used instead of those the config names
    (the soak bench runs the real trc driver on the simulator's pty, with cameras that
    render that simulator); the daemon opens and closes them as its own."""

    def __init__(self, config: Config, *, once: bool = False, notifier: Notifier | None = None,
                 motion: MotionController | None = None,
                 cameras: StereoCamera | None = None) -> None:
        self.config = config
        self.notifier = notifier or Notifier()
        self._given = (motion, cameras)
        self.head = config.head.name
        self.once = once
        self.model = config.model
        self.motion: MotionController | None = None
        self.cameras: StereoCamera | None = None
        self.explorer: Explorer | None = None
        self.bus: Bus | None = None
        self.cancel = threading.Event()
        self.stopping = threading.Event()
        self.ready = threading.Event()
        self._mode = "starting"
        self.jobs: queue.Queue[Job] = queue.Queue()
        self.current: Job | None = None
        self.last_result: ExploreResult | None = None
        self.points: deque[DepthPoint] = deque(maxlen=1000)     # the latest, for status
        self.points_measured = 0
        self.depth_map = DepthMap()      # the cyclopean map, over all explorations
        self._ids = itertools.count(1)
        self._lock = threading.Lock()
        self._publisher: threading.Thread | None = None
        self.started = time.monotonic()
        self.error: str | None = None
        self._views = (0, 0)              # views of the running exploration: done, total
        self.fault: Fault | None = None   # recovering from it
        self.stalled: Fault | None = None
        self.recovery_stats: dict[str, Any] = {
            "link_faults": 0, "homing_lost": 0, "recoveries": 0, "rehomed": 0,
            "rehoming_stopped": 0, "transient_errors": 0, "stalls": 0,
            "longest_recovery_s": 0.0,
            "last_recovery_s": None}
        self.recoveries: deque[float] = deque(maxlen=1000)    # durations [s]
        self._link_suspect: str | None = None   # a communication error not yet looked at
        self._link_checked_s = 0.0               # monotonic time of the last idle check
        self._stop_pending = threading.Event()   # a stop the controller has yet to take
        self._resets_seen = 0
        self._beat_s = time.monotonic()          # the control thread's last sign of life
        self._stalled_job: int | None = None
        self._supervisor: threading.Thread | None = None

    # ---- mode and status ---------------------------------------------------------------------
    @property
    def mode(self) -> str:
        return self._mode

    @mode.setter
    def mode(self, value: str) -> None:
        changed = value != self._mode
        self._mode = value
        if changed:
            self.notifier.status(self.status_line())

    def status_line(self) -> str:
        """One line for ``systemctl status``."""
        if self.stalled is not None:
            return f"stalled: {self.stalled.reason}"
        if self.fault is not None:
            tries = f" (attempt {self.fault.attempts + 1})" if self.fault.attempts else ""
            what = "re-homing" if self._mode == "homing" else "recovering"
            return f"fault: {self.fault.reason}; {what}{tries}"
        job = self.current
        if self._mode in ("exploring", "fixating", "homing") and job is not None:
            return f"{self._mode} (job {job.id}); {self.points_measured} depth points so far"
        if self._mode == "idle":
            where = ", ".join(self.config.zenoh.listen) or "its connections"
            return (f"idle: head {self.head!r} serving on {where}; {self.points_measured} "
                    f"depth points, {self.recovery_stats['recoveries']} recoveries")
        return {"starting": "starting: opening the bus, the controller and the cameras",
                "homing": "homing the head", "stopping": "stopping: axes stopped, closing",
                "stopped": "stopped"}.get(self._mode, self._mode)

    def _beat(self) -> None:
        self._beat_s = time.monotonic()

    # ---- lifecycle -------------------------------------------------------------------------
    def run(self) -> int:
        """Serve until :meth:`shutdown` (or, with ``once``, one exploration). Exit status;
        on failure :attr:`error` says why in one line (the caller reports it)."""
        previous_hook = threading.excepthook
        threading.excepthook = self._thread_died
        self._supervisor = threading.Thread(target=self._supervise, name="headd-supervisor",
                                            daemon=True)
        self._supervisor.start()
        try:
            self._start()
            if self.once and self.explorer is None:
                self.error = 'cannot explore: no cameras (cameras.backend = "none")'
                return 1
            if self.explorer is not None and (self.once or self.config.daemon.explore_on_start):
                self._explore_on_start()
            self._resets_seen = self.motion.resets_detected if self.motion else 0
            self.ready.set()
            self.notifier.ready(self.status_line())
            while not self.stopping.is_set():
                self._beat()
                if self._needs_recovery():
                    self._recover()
                    continue
                try:
                    job = self.jobs.get(timeout=0.1)
                except queue.Empty:
                    self._check_link()
                    continue
                self._run_job(job)
                if self.once and job.kind == "explore":
                    break
            return 0
        except Cancelled:
            return 0                       # shut down while starting
        except (HeadError, CommandError, ConfigError) as err:
            self.error = str(err)
            return 1
        except BusError as err:
            self.error = bus_failure(err, self.config)
            return 1
        except Exception as err:           # a bug: the axes are stopped below all the same
            self.error = f"internal error: {err}"
            log.exception("the daemon failed")
            return 1
        finally:
            self._stop()
            threading.excepthook = previous_hook

    def _explore_on_start(self) -> None:
        try:
            self.submit_explore(self.config.daemon.azimuth, self.config.daemon.elevation)
        except CommandError as err:        # a stop during the homing left the head unhomed
            if self.once:
                raise
            log.warning("not exploring on start: %s", err)

    def shutdown(self) -> None:
        """From a signal handler or another thread: stop what runs, then exit."""
        self.cancel.set()
        self.stopping.set()

    def _thread_died(self, args: threading.ExceptHookArgs) -> None:
        """A thread of the daemon ended on an exception: say so, and stop the axes."""
        log.error("thread %s died", args.thread.name if args.thread else "?",
                  exc_info=(args.exc_type, args.exc_value, args.exc_traceback))
        if self.motion is not None and self.motion.is_open:
            self._safe_stop()

    def _start(self) -> None:
        """Open everything that can fail without moving the head — the files, the bus, the
        controller (identified, not yet moved), the cameras — and only then home: a daemon
        that cannot serve must not have moved the head. Commands that come meanwhile are
        refused with the reason (:meth:`_until_ready`); the state is published from the
        time the controller answers."""
        given_motion, given_cameras = self._given
        z = self.config.zenoh
        password = read_secret(z.password_file, "zenoh.password_file") if z.password_file else ""
        self.bus = Bus(self.head, BusSettings(z.mode, z.listen, z.connect,
                                              users_file=z.users_file, operators=z.operators,
                                              routers=z.routers, user=z.user,
                                              password=password))
        self.bus.open()
        handlers = {"fixate": self.cmd_fixate, "explore": self.cmd_explore,
                    "stop": self.cmd_stop, "home": self.cmd_home, "status": self.cmd_status}
        self.bus.serve({name: self._until_ready(name, handler)
                        for name, handler in handlers.items()})
        self.motion = given_motion or make_motion(self.config, WALL_CLOCK)
        self.motion.open()
        self.cameras = given_cameras or make_cameras(self.config, self.motion, WALL_CLOCK)
        if self.cameras is not None:
            self.cameras.open()
            region = ExploreSettings(azimuth=self.config.daemon.azimuth,
                                     elevation=self.config.daemon.elevation)
            # On the simulator the scene knows the true depth: carried in the samples.
            truth = getattr(self.cameras, "truth", None)
            self.explorer = Explorer(self.motion, self.cameras, self.model, WALL_CLOCK, region,
                                     truth=truth, on_point=self._on_point,
                                     on_cycle=self._on_cycle, on_view=self._on_view,
                                     cancel=self.cancel)
        self._publisher = threading.Thread(target=self._publish_state, name="headd-state",
                                           daemon=True)
        self._publisher.start()
        self.motion.activate()
        self.mode = "homing"
        try:
            self._home()
        except Cancelled:
            if self.stopping.is_set():
                raise
            self._safe_stop()               # an axis that started homing holds
            log.warning("homing stopped by a stop command: the head is not homed; send home")
        self.mode = "idle"

    def _until_ready(self, name: str, handler: Callable[[dict[str, Any]], Any]
                     ) -> Callable[[dict[str, Any]], Any]:
        """``handler``, refusing its command with the reason until the head is homed and
        serving; ``status`` and ``stop`` are taken at any time. A stop before the
        controller is open keeps the head from homing at all."""
        def gate(payload: dict[str, Any]) -> Any:
            if not self.ready.is_set():
                if name == "stop" and (self.motion is None or not self.motion.is_open):
                    validate_empty("stop", payload)
                    self.cancel.set()            # seen by the homing to come: no HM at all
                    return {"stopped": True, "was": self.mode}
                if name not in ("stop", "status"):
                    raise CommandError(f"{name}: the daemon is starting ({self.status_line()});"
                                       " try again when it is idle")
            return handler(payload)
        return gate

    def _home(self, timeout_s: float = 60.0) -> dict[str, Any]:
        """Home every axis and wait, giving up at once on ``stop`` or shutdown (the caller
        stops the axes: a failed job, or the daemon's own stop)."""
        motion = self.motion
        assert motion is not None

        def check() -> None:
            self._beat()
            if self.cancel.is_set() or self.stopping.is_set():
                raise Cancelled("homing stopped")

        check()                              # a stop already sent: no HM at all
        self._send_home()
        return motion.wait_homed(timeout_s=timeout_s, check=check)

    def _send_home(self, attempts: int = 3) -> None:
        """Start homing. HM is not repeated blindly (the controller refuses it while an
        axis homes): after a lost request or reply, it is sent again only to the axes
        that are neither homing nor homed."""
        motion = self.motion
        assert motion is not None
        axes: list[str] | None = None
        for attempt in range(attempts):
            try:
                motion.home(axes)
                return
            except HeadError as err:
                if not is_link_error(err) or attempt == attempts - 1:
                    raise
                log.warning("home: %s; looking at what the axes do", err)
                states = motion.read_state()
                axes = [n for n, st in states.items() if not st.homed and st.in_position]
                if not axes:
                    return

    def _stop(self) -> None:
        self.stopping.set()
        self.cancel.set()
        self.mode = "stopping"
        self.notifier.stopping(self.status_line())
        if self.motion is not None and self.motion.is_open:
            try:
                self.motion.stop()                  # the axes first
            except HeadError as err:
                log.error("could not stop the axes: %s", err)
        if self._publisher is not None:
            self._publisher.join(timeout=1.0)
        if self._supervisor is not None:
            self._supervisor.join(timeout=1.0)
        while True:                                 # nothing queued is left hanging
            try:
                job = self.jobs.get_nowait()
            except queue.Empty:
                break
            job.future.set_exception(CommandError(f"{job.kind}: the daemon is stopping"))
        if self.bus is not None:
            self.bus.close()
        if self.cameras is not None:
            self.cameras.close()
        if self.motion is not None:
            self.motion.close()
        self.mode = "stopped"
        self.notifier.close()

    # ---- jobs ------------------------------------------------------------------------------
    def _submit(self, kind: str, run: Callable[[], Any]) -> Job:
        with self._lock:
            if self.stopping.is_set():
                raise CommandError(f"{kind}: the daemon is stopping")
            if self.fault is not None:
                raise CommandError(f"{kind}: the daemon is recovering from a fault "
                                   f"({self.fault.reason}); try again when it is idle")
            if self.stalled is not None:
                raise CommandError(f"{kind}: the control loop is stalled "
                                   f"({self.stalled.reason})")
            if self.current is not None or not self.jobs.empty():
                busy = self.current.kind if self.current else "a queued job"
                raise CommandError(f"{kind}: busy ({busy}); send stop first")
            job = Job(next(self._ids), kind, run)
            # A stop from now on concerns this job: clear the last one's here, not when
            # the job starts, or a stop sent in between would be lost.
            self.cancel.clear()
            self.jobs.put(job)
            self.current = job
            return job

    def _run_job(self, job: Job) -> None:
        self.mode = {"explore": "exploring", "fixate": "fixating", "home": "homing"}[job.kind]
        self._views = (0, 0)
        ending, reason = "done", ""
        result: Any = None
        failure: CommandError | None = None
        try:
            if self.cancel.is_set() or self.stopping.is_set():
                raise Cancelled("stopped before it started")
            result = job.run()
            if self._stalled_job == job.id:
                raise Cancelled("the control loop stalled during it; the axes were stopped")
        except Exception as err:
            ending = "stopped" if isinstance(err, Cancelled) else "failed"
            reason = str(err)
            if self._stalled_job == job.id:
                reason = "the control loop stalled during it; the axes were stopped"
            if not isinstance(err, (Cancelled, FixationFailed, HeadError)):
                log.exception("%s failed", job.kind)    # a bug: say so, and stop anyway
                reason = f"internal error: {err}"
            elif isinstance(err, HeadError):
                log.error("%s failed: %s", job.kind, err)
            self._safe_stop()          # never leave the motors moving after a failure
            cause = err if isinstance(err, HeadError) else err.__cause__
            if cause is not None and is_link_error(cause):
                self._suspect(cause)
            failure = CommandError(f"{job.kind}: {reason}")
        finally:
            if job.kind == "explore":
                # Every end of an exploration is announced, so that a client waiting for
                # it stops waiting.
                outcome = (self.last_result.outcome if ending == "done" and self.last_result
                           else f"{ending}: {reason}")
                self._publish_map(ending, outcome=outcome, job_id=job.id)
            with self._lock:
                self.current = None
            self.mode = "idle"
        # Answered only now that the daemon is free: a client that sends its next command
        # the moment it has the reply must not find the daemon still busy with this one.
        if failure is not None:
            job.future.set_exception(failure)
        else:
            job.future.set_result(result)

    def _safe_stop(self) -> None:
        try:
            assert self.motion is not None
            self.motion.stop()
        except HeadError as err:
            log.error("could not stop the axes: %s", err)

    # ---- faults and recovery (on the control thread) ------------------------------------
    def _suspect(self, err: BaseException) -> None:
        """A communication error, from any thread: the control thread will look at it."""
        if self.fault is None and self._link_suspect is None:
            self._link_suspect = str(err)

    def _needs_recovery(self) -> bool:
        assert self.motion is not None
        return (self._link_suspect is not None
                or self.motion.resets_detected != self._resets_seen)

    def _recover(self) -> None:
        """Find out what is wrong and put it right: reopen a lost or untrustworthy link
        (with backoff) and re-home a controller that lost its homing. Returns when the
        head serves again, or the daemon is stopping."""
        motion = self.motion
        assert motion is not None
        t0 = time.monotonic()
        suspect, self._link_suspect = self._link_suspect, None
        # A stop sent before the fault must not cancel the re-homing that ends it; one
        # the controller has not taken yet must.
        self.cancel.clear()
        if self._stop_pending.is_set():
            self.cancel.set()
        link_lost = False
        reason = ""
        if suspect is not None:
            try:
                self._check_controller()     # one bad exchange, or the link itself?
            except HeadError as err:
                # A controller that refuses one command (a drive busy) has its link.
                link_lost = is_link_error(err)
                reason = fault_reason(err)
        homing_lost = motion.resets_detected != self._resets_seen
        if not link_lost and not homing_lost:
            self.recovery_stats["transient_errors"] += 1
            log.info("the controller answers again after: %s", suspect)
            self._send_pending_stop()
            return
        if not link_lost:
            reason = "the controller lost its homing (was it reset?)"
        self.recovery_stats["link_faults" if link_lost else "homing_lost"] += 1
        log.error("fault: %s; stopping the axes and recovering", reason)
        self.fault = Fault(reason)
        self.mode = "fault"
        self._publish_fault_state()
        self._safe_stop()                    # where it can: a silent controller may listen
        delay = self.config.daemon.reconnect_initial_s
        while not self.stopping.is_set():
            self._beat()
            try:
                self._restore(link_lost, t0)
                break
            except Cancelled:
                self._safe_stop()            # a homing already started must not go on
                if self.stopping.is_set():
                    return
                # A stop is obeyed even here; the link is back, homing waits for a home.
                log.warning("re-homing stopped by a stop command: the head is not homed")
                self.recovery_stats["rehoming_stopped"] += 1
                break
            except HeadError as err:
                self.fault.attempts += 1
                link_lost = is_link_error(err) or not motion.is_open
                log.warning("recovery attempt %d failed: %s; next in %.2g s",
                            self.fault.attempts, err, delay)
                self._mode = "fault"
                self.notifier.status(self.status_line())
                if motion.is_open:
                    self._safe_stop()
                self._wait_alive(delay)
                delay = min(2 * delay, self.config.daemon.reconnect_max_s)
        if self.stopping.is_set():
            return
        self._send_pending_stop()            # one that came while the last attempt ran
        self._resets_seen = motion.resets_detected
        took = time.monotonic() - t0
        self.recoveries.append(took)
        stats = self.recovery_stats
        stats["recoveries"] += 1
        stats["last_recovery_s"] = round(took, 3)
        stats["longest_recovery_s"] = round(max(stats["longest_recovery_s"], took), 3)
        log.warning("recovered from %r in %.2f s", reason, took)
        self.fault = None
        self.mode = "idle"

    def _restore(self, link_lost: bool, t0: float) -> None:
        """One attempt to serve again: the link reopened, a stop sent during the fault
        sent first, the link checked, motion activated, the head re-homed if it must."""
        motion = self.motion
        assert motion is not None
        if link_lost:
            motion.reconnect()               # stops whatever moves, once it answers
            log.warning("serial link reopened after %.2f s", time.monotonic() - t0)
        if self._stop_pending.is_set():
            motion.stop()                    # before anything else goes to the axes
            self._stop_pending.clear()
        self._check_controller()
        motion.activate()
        if motion.needs_homing:
            self.mode = "homing"
            self._home()
            self.recovery_stats["rehomed"] += 1

    def _check_controller(self) -> None:
        """What a suspect link must pass to be trusted again: the driver's check of the
        link, which a lagging or refusing controller cannot pass, and a plausible state."""
        assert self.motion is not None
        self.motion.verify()
        self.motion.read_state()

    def _check_link(self) -> None:
        """About once a second while idle, the driver's check of the link: the state reads
        alone cannot tell a controller an exchange behind (each gets a reply of the same
        form), and a refusal or a lost line shows here first when nothing else is sent."""
        now = time.monotonic()
        if now - self._link_checked_s < LINK_CHECK_S or self.motion is None:
            return
        self._link_checked_s = now
        try:
            self.motion.verify()
        except HeadError as err:
            log.warning("link check failed: %s", err)
            if is_link_error(err):
                self._suspect(err)

    def _send_pending_stop(self) -> None:
        """A stop the controller could not take when it came: now that it answers."""
        if not self._stop_pending.is_set():
            return
        assert self.motion is not None
        try:
            self.motion.stop()
            self._stop_pending.clear()
        except HeadError as err:             # still pending: the next recovery sends it
            log.error("could not send the stop that waited for the link: %s", err)
            if is_link_error(err):
                self._suspect(err)

    def _wait_alive(self, seconds: float) -> None:
        """Wait on the control thread (unless stopping), showing it is alive: a backoff
        is no stall."""
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0 and not self.stopping.is_set():
            self._beat()
            self.stopping.wait(min(0.1, left))

    def _publish_fault_state(self) -> None:
        if self.bus is not None and self.motion is not None:
            fault = self.fault or self.stalled
            self.bus.publish("state", state_message(self.head, self.motion.last_state,
                                                    self.mode, fault.to_json() if fault
                                                    else None))

    # ---- the supervisor: stalls and the systemd watchdog --------------------------------
    def _alive_s(self) -> float:
        """Seconds since the control thread last showed it is alive: its loop, its
        callbacks, and — while a job runs — the state reads the job makes (the state
        thread reads only when no job runs)."""
        last = self._beat_s
        motion = self.motion
        if self.current is not None and motion is not None and motion.last_read_s is not None:
            last = max(last, motion.last_read_s)
        return time.monotonic() - last

    def _supervise(self) -> None:
        interval = self.notifier.watchdog_interval_s
        limit = self.config.daemon.stall_limit_s
        if interval is not None and 2 * interval <= limit:
            log.warning("the service manager's watchdog (%g s) is not longer than "
                        "daemon.stall_limit_s (%g s): it will restart headd before headd "
                        "notices a stall", 2 * interval, limit)
        tick = 0.05
        next_ping = time.monotonic()
        while True:
            now = time.monotonic()
            wake = now + tick if interval is None else min(now + tick, next_ping)
            if self.stopping.wait(max(0.0, wake - now)):
                return
            try:
                now = time.monotonic()
                silent = self._alive_s()
                if self.ready.is_set() and silent > limit and self.stalled is None:
                    self._on_stall(silent, limit)
                elif silent <= limit and self.stalled is not None:
                    log.warning("the control loop is alive again after %s",
                                self.stalled.reason)
                    self.stalled = None
                    self.notifier.status(self.status_line())
                if interval is not None and now >= next_ping:
                    if self.stalled is None:
                        self.notifier.watchdog()
                    next_ping += interval
                    if next_ping <= now:        # fell behind (a suspended process)
                        next_ping = now + interval
            except Exception:                   # keep supervising, and never leave motion
                log.exception("supervisor")
                self._safe_stop()

    def _on_stall(self, silent_s: float, limit_s: float) -> None:
        self.recovery_stats["stalls"] += 1
        self.stalled = Fault(f"control loop silent for {silent_s:.1f} s (limit {limit_s:g} s); "
                             "axes stopped")
        job = self.current
        self._stalled_job = job.id if job is not None else None
        log.error("%s", self.stalled.reason)
        self.cancel.set()
        if self.motion is not None and self.motion.is_open:
            self._safe_stop()
        self.notifier.status(self.status_line())
        self._publish_fault_state()

    def _require_homed(self, kind: str) -> None:
        assert self.motion is not None
        unhomed = self.motion.needs_homing
        if unhomed:
            raise CommandError(f"{kind}: {', '.join(unhomed)} not homed (the controller was "
                               "reset, or a stop ended its homing); send home first")

    def submit_explore(self, azimuth: tuple[float, float], elevation: tuple[float, float]) -> Job:
        if self.explorer is None:
            raise CommandError('explore: no cameras configured (cameras.backend = "none")')
        self._require_homed("explore")
        explorer = self.explorer

        def run() -> ExploreResult:
            explorer.settings = ExploreSettings(azimuth=azimuth, elevation=elevation)
            self.last_result = None
            result = explorer.explore()
            self.last_result = result
            return result

        return self._submit("explore", run)

    # ---- commands (on Zenoh threads) ---------------------------------------------------------
    def cmd_fixate(self, payload: dict[str, Any]) -> Future:
        az, el = validate_fixate(payload, self.model)
        if self.explorer is None:
            raise CommandError("fixate: no cameras configured")
        self._require_homed("fixate")
        assert self.motion is not None
        joints = {n: s.position_deg for n, s in self.motion.last_state.items()}
        if saccade(self.model, joints, direction_of(az, el)) is None:
            raise CommandError(f"fixate: no saccade to azimuth {az:g}, elevation {el:g} "
                               "within the soft limits")
        explorer = self.explorer

        def run() -> dict[str, Any]:
            # From a known start, as each exploration view: the head turned to the target,
            # both cameras verged at the start distance.
            pan = self.model.axes["pan"]
            explorer.look(min(max(az, pan.min_deg), pan.max_deg))
            point = explorer.fixate(direction_of(az, el))
            self._on_point(point)
            return {"point": self._point_message(point)}

        return self._submit("fixate", run).future

    def cmd_explore(self, payload: dict[str, Any]) -> dict[str, Any]:
        region = self.config.daemon.azimuth, self.config.daemon.elevation
        az, el = validate_explore(payload, self.model, region)
        job = self.submit_explore(az, el)
        return {"accepted": True, "job": job.id, "azimuth": list(az), "elevation": list(el)}

    def cmd_stop(self, payload: dict[str, Any]) -> dict[str, Any]:
        """Cancel the job and stop the axes. While the link is down or untrustworthy the
        stop is kept: sent first when the link is back, and the head is not re-homed."""
        validate_empty("stop", payload)
        was = self.mode
        self.cancel.set()
        motion = self.motion
        assert motion is not None
        fault = self.fault
        why = "the link to the controller is down"
        if motion.is_open:
            try:
                motion.stop()
            except HeadError as err:
                if fault is None and not is_link_error(err):
                    raise CommandError(f"stop: the controller did not take the stop ({err}); "
                                       "the running job is cancelled") from err
                self._suspect(err)
                why = str(err)
            else:
                self._stop_pending.clear()
                reply = {"stopped": True, "was": was, "sent": True, "pending": False}
                if fault is not None:
                    reply["note"] = (f"recovering from a fault ({fault.reason}): the head is "
                                     "not re-homed; if it needs it, send home when idle")
                return reply
        self._stop_pending.set()
        return {"stopped": True, "was": was, "sent": False, "pending": True,
                "note": f"the controller cannot take the stop now ({why}): it is sent first "
                        "when the link is back, and the head is not re-homed; send home when "
                        "it is idle"}

    def cmd_home(self, payload: dict[str, Any]) -> Future:
        validate_empty("home", payload)
        motion = self.motion
        assert motion is not None

        def run() -> dict[str, Any]:
            states = self._home()
            return {"axes": {n: s.to_json() for n, s in states.items()}}

        return self._submit("home", run).future

    def cmd_status(self, payload: dict[str, Any]) -> dict[str, Any]:
        validate_empty("status", payload)
        motion = self.motion                  # None while the daemon starts
        job = self.current
        return {"head": self.head, "mode": self.mode, "uptime_s": round(time.monotonic()
                                                                        - self.started, 3),
                "job": None if job is None else {"id": job.id, "kind": job.kind},
                "points": self.points_measured,
                "controller": motion.info.to_json() if motion and motion.info else None,
                "axes": {n: s.to_json() for n, s in motion.last_state.items()} if motion
                else {},
                "fault": None if self.fault is None else self.fault.to_json(),
                "stalled": None if self.stalled is None else self.stalled.to_json(),
                "recovery": dict(self.recovery_stats),
                "bus": {key: getattr(self.bus, key, 0)
                        for key in ("sent", "dropped", "commands", "refused")}}

    # ---- publishing --------------------------------------------------------------------------
    def _point_message(self, point: DepthPoint) -> dict[str, Any]:
        res = min(self.model.axes["left_vergence"].resolution_deg,
                  self.model.axes["right_vergence"].resolution_deg)
        sigma = vergence_sigma_mm(point.z_mm, self.model.geometry.baseline_mm, res)
        return depth_point_message(self.head, point, sigma, self.current.id
                                   if self.current else None)

    def _on_point(self, point: DepthPoint) -> None:
        self._beat()
        self.points.append(point)
        self.points_measured += 1
        self.depth_map.add(point.azimuth_deg, point.elevation_deg, point.z_mm)
        if self.bus is not None:
            self.bus.publish("depth/point", self._point_message(point))
            self._publish_map("running")

    def _on_cycle(self, cycle: LoopCycle) -> None:
        self._beat()
        if self.bus is not None:
            step = cycle.step
            self.bus.publish("vergence", vergence_message(self.head, step.level, step.dc_px,
                                                          step.delta_deg, step.converged))

    def _on_view(self, done: int, total: int) -> None:
        self._beat()
        self._views = (done, total)
        self._publish_map("running")

    def _publish_map(self, status: str, *, outcome: str | None = None,
                     job_id: int | None = None) -> None:
        if self.bus is None or self.explorer is None:
            return
        done, total = self._views
        job = job_id if job_id is not None else (self.current.id if self.current else None)
        message = depth_map_message(self.head, self.depth_map, job, status, done, total)
        if outcome is not None:
            message["outcome"] = outcome
        self.bus.publish("depth/map", message)

    def _publish_state(self) -> None:
        period = 1.0 / self.config.daemon.state_rate_hz
        next_t = time.monotonic()
        while not self.stopping.is_set():
            try:
                assert self.motion is not None
                fault = self.fault or self.stalled
                # While a job runs, its own reads keep the state fresh: do not add a read;
                # nor while the control thread recovers the link (the last state is sent).
                states = (self.motion.last_state if self.current or fault
                          or self._link_suspect else self.motion.read_state())
                if self.bus is not None and states:
                    self.bus.publish("state", state_message(
                        self.head, states, self.mode, fault.to_json() if fault else None))
            except HeadError as err:
                log.warning("state read failed: %s", err)
                if is_link_error(err):
                    self._suspect(err)
            except Exception:              # the state must keep coming: log, go on
                log.exception("state publication failed")
            next_t += period
            self.stopping.wait(max(0.0, next_t - time.monotonic()))
