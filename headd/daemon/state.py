"""What the daemon's threads share — the control thread, Zenoh's callback threads, the state
publisher and the supervisor — with the records they hand each other (a job, a fault, the
counts of recoveries), and the one way to change the mode. The parts that act on it
(jobs, recovery, axes, supervision) import it; it imports none of them."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import asdict, dataclass, field
from typing import Any

from headd.bus import Bus
from headd.config import Config
from headd.daemon.mode import Mode
from headd.drivers.clock import WALL_CLOCK, Clock
from headd.drivers.interface import MotionController, StereoCamera
from headd.explorer import Explorer
from headd.ros2.output import Ros2Output
from headd.systemd import Notifier


@dataclass
class Job:
    """``targets``: the angles a job sends axes to (a move's), what a job superseding it
    counts from; ``superseded_by``: the job that took over from it; ``abandoned``: why it
    must not start (the job it took over from failed or was stopped)."""

    id: int
    kind: str
    run: Callable[[], Any]
    future: Future = field(default_factory=Future)
    targets: dict[str, float] = field(default_factory=dict)
    superseded_by: Job | None = None
    abandoned: str | None = None
    faults_before: int = 0          # the daemon's faults when it was queued


@dataclass
class Fault:
    """What the daemon is recovering from."""

    reason: str
    since: float = field(default_factory=time.time)       # epoch seconds
    attempts: int = 0                                      # failed attempts to recover

    def to_json(self) -> dict[str, Any]:
        return {"reason": self.reason, "since": round(self.since, 3), "attempts": self.attempts}


@dataclass
class RecoveryStats:
    """The daemon's counts of faults and recoveries since it started (``status``'s
    ``recovery``)."""

    link_faults: int = 0
    homing_lost: int = 0
    recoveries: int = 0
    rehomed: int = 0
    rehoming_stopped: int = 0
    transient_errors: int = 0
    stalls: int = 0
    longest_recovery_s: float = 0.0
    last_recovery_s: float | None = None

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @property
    def faults(self) -> int:
        """The faults declared (a link lost, a homing lost), transient errors aside."""
        return self.link_faults + self.homing_lost

    def recovered(self, took_s: float) -> None:
        self.recoveries += 1
        self.last_recovery_s = round(took_s, 3)
        self.longest_recovery_s = round(max(self.longest_recovery_s, took_s), 3)


class DaemonState:
    """The daemon's parts once open (``motion``, ``bus``, ``cameras``, ``explorer``: None
    until then), its events, its mode and faults, the running job. Each part of the daemon
    is given this object; none holds a copy of what is here."""

    def __init__(self, config: Config, notifier: Notifier, clock: Clock = WALL_CLOCK) -> None:
        self.config = config
        self.clock = clock                       # the head's: every wait and time here
        self.notifier = notifier
        self.head = config.head.name
        self.started = clock.monotonic()
        self.motion: MotionController | None = None
        self.bus: Bus | None = None
        self.explorer: Explorer | None = None
        self.cameras: StereoCamera | None = None  # None: cameras.backend = "none"
        self.ros2: Ros2Output | None = None      # with [ros2] enabled
        self.cancel = threading.Event()          # the running job, or the homing, ends
        self.stopping = threading.Event()        # the daemon shuts down
        self.ready = threading.Event()           # homed (or told not to) and serving
        self._mode = Mode.STARTING
        self.current: Job | None = None          # the job queued or running
        self.fault: Fault | None = None          # recovering from it
        self.stalled: Fault | None = None        # the control loop is silent
        self.stalled_job: int | None = None      # the job that was running when it stalled
        self.link_suspect: str | None = None     # a communication error not yet looked at
        self.stop_pending = threading.Event()    # a stop the controller has yet to take
        self.points_measured = 0
        self.recovery_stats = RecoveryStats()
        self.beat_s = clock.monotonic()          # the control thread's last sign of life

    # ---- the mode ----------------------------------------------------------------------------
    @property
    def mode(self) -> Mode:
        return self._mode

    def set_mode(self, mode: Mode, *, announce: bool = False) -> None:
        """The one way to change the mode. A change is announced (STATUS=); ``announce``
        sends the status line even when the mode stays, because what it says changed."""
        changed = mode != self._mode
        self._mode = mode
        if changed or announce:
            self.announce()

    def announce(self) -> None:
        """The status line to the service manager (STATUS=)."""
        self.notifier.status(self.status_line())

    def status_line(self) -> str:
        """One line for ``systemctl status``."""
        mode = self._mode
        if self.stalled is not None:
            return f"stalled: {self.stalled.reason}"
        if self.fault is not None:
            tries = f" (attempt {self.fault.attempts + 1})" if self.fault.attempts else ""
            what = "re-homing" if mode is Mode.HOMING else "recovering"
            return f"fault: {self.fault.reason}; {what}{tries}"
        job = self.current
        if mode in (Mode.EXPLORING, Mode.FIXATING, Mode.HOMING, Mode.MOVING) and job is not None:
            return f"{mode.value} (job {job.id}); {self.points_measured} depth points so far"
        if mode is Mode.IDLE:
            where = ", ".join(self.config.zenoh.listen) or "its connections"
            return (f"idle: head {self.head!r} serving on {where}; {self.points_measured} "
                    f"depth points, {self.recovery_stats.recoveries} recoveries")
        return {Mode.STARTING: "starting: opening the bus, the controller and the cameras",
                Mode.HOMING: "homing the head", Mode.STOPPING: "stopping: axes stopped, closing",
                Mode.STOPPED: "stopped"}.get(mode, mode.value)

    # ---- signs of life and of trouble ------------------------------------------------------
    def beat(self) -> None:
        """The control thread is alive (its loop, its callbacks, its waits): the supervisor
        watches for it."""
        self.beat_s = self.clock.monotonic()

    def suspect(self, err: BaseException) -> None:
        """A communication error, from any thread: the control thread will look at it."""
        if self.fault is None and self.link_suspect is None:
            self.link_suspect = str(err)
