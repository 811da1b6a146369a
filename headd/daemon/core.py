"""The daemon: its parts composed, its start and its stop.

It starts in a fixed order — config (already validated), bus, motion controller,
cameras, and only then the first motion (homing), so that a daemon that cannot serve has
not moved the head — and stops in reverse in ``finally``, the axes stopped first.
Commands arrive on Zenoh threads and become jobs for the one control thread; ``stop``
acts at once. Faults are handled on the control thread between jobs
(:mod:`headd.daemon.recovery`); a supervisor thread watches the control thread
(:mod:`headd.daemon.supervision`).
"""

from __future__ import annotations

import logging
import re
import threading
from collections import deque
from concurrent.futures import Future
from typing import Any

from headd.assembly import assemble, shared_clock
from headd.bus import Bus, BusError, BusSettings
from headd.bus.messages import CommandError
from headd.camerafeed import tap
from headd.config import Config, ConfigError, read_secret
from headd.daemon.axes import home, safe_stop
from headd.daemon.commands import Commands
from headd.daemon.images import FrameJoints, camera_images
from headd.daemon.jobs import Jobs
from headd.daemon.mode import Mode
from headd.daemon.publishing import Publisher
from headd.daemon.recovery import Recovery
from headd.daemon.state import DaemonState, Fault, Job, RecoveryStats
from headd.daemon.supervision import Supervisor
from headd.depth import DepthMap
from headd.drivers.clock import joined, leaping
from headd.drivers.errors import HeadError
from headd.drivers.interface import MotionController, StereoCamera
from headd.drivers.model import SIDES
from headd.explorer import Cancelled, Explorer, ExploreResult, ExploreSettings
from headd.ros2.daemon import connect_endpoints, open_ros2, ros2_access
from headd.systemd import Notifier

log = logging.getLogger(__name__)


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
                hint = ""
                if "in use" in reason:
                    # rmw_zenohd's port too: the daemon beside it joins it (docs/messages.md).
                    rmw = ("; 7447 is also ROS 2's router's, rmw_zenohd: see ros2.router"
                           if address.endswith(":7447") else "")
                    hint = f" (another headd, or another program, has it{rmw})"
                return f"cannot {verb} {endpoint}: {reason}{hint}; change {key} in {config.source}"
    where = ", ".join((*z.listen, *z.connect)) or "no endpoint"
    return (f"cannot open the Zenoh bus on {where}: {reason}; check zenoh.listen and "
            f"zenoh.connect in {config.source}")


def failure(err: Exception, config: Config) -> str:
    """One line for what ended the daemon: an expected failure in its own words, a bug
    as an internal error (logged with its traceback)."""
    if isinstance(err, (HeadError, CommandError, ConfigError)):
        return str(err)
    if isinstance(err, BusError):
        return bus_failure(err, config)
    log.exception("the daemon failed")
    return f"internal error: {err}"


def close_all(parts: tuple[Any, ...]) -> None:
    """Close each part in turn (None: never made), the next even if one fails."""
    for part in parts:
        if part is not None:
            try:
                part.close()
            except Exception as err:            # the next part must close all the same
                log.error("closing the %s failed: %s", type(part).__name__, err)


def _shared(name: str, doc: str) -> Any:
    """A read-only attribute of the daemon that is its shared state's ``name``."""
    return property(lambda self: getattr(self.state, name), doc=doc)


class Daemon:
    """``motion`` and ``cameras``, when given, are used instead of those the config names
    (the soak bench runs the real trc driver on the simulator's pty, with cameras that
    render that simulator); the daemon opens and closes them as its own."""

    motion: MotionController | None = _shared("motion", "the motion controller, once made")
    bus: Bus | None = _shared("bus", "the bus, once made")
    cameras: StereoCamera | None = _shared("cameras", "the cameras, once made (or None)")
    explorer: Explorer | None = _shared("explorer", "the explorer, if there are cameras")
    mode: Mode = _shared("mode", "what the daemon is doing")
    current: Job | None = _shared("current", "the job queued or running")
    fault: Fault | None = _shared("fault", "the fault it is recovering from")
    stalled: Fault | None = _shared("stalled", "the control loop's stall")
    cancel: threading.Event = _shared("cancel", "set: the running job (or homing) ends")
    stopping: threading.Event = _shared("stopping", "set: the daemon shuts down")
    ready: threading.Event = _shared("ready", "set: homed (or told not to) and serving")
    recovery_stats: RecoveryStats = _shared("recovery_stats", "faults and recoveries")
    points_measured: int = _shared("points_measured", "depth points since it started")

    def __init__(self, config: Config, *, once: bool = False, notifier: Notifier | None = None,
                 motion: MotionController | None = None,
                 cameras: StereoCamera | None = None) -> None:
        self.config = config
        self.notifier = notifier or Notifier()
        self._given = (motion, cameras)
        self.head = config.head.name
        self.once = once
        self.model = config.model
        self.error: str | None = None
        self.clock = shared_clock(config, motion)
        self.state = DaemonState(config, self.notifier, self.clock)
        settings = config.daemon
        self.publisher = Publisher(self.state, self.model, settings.state_rate_hz)
        self.jobs = Jobs(self.state, new_job=self.publisher.new_job,
                         announce_map=self.publisher.publish_map)
        self.recovery = Recovery(self.state, settings, self.publisher.publish_fault_state)
        self.supervisor = Supervisor(self.state, settings.stall_limit_s,
                                     self.publisher.publish_fault_state)
        self.commands = Commands(self.state, config, self.jobs, self.publisher)

    @property
    def last_result(self) -> ExploreResult | None:
        """The last exploration's result, once it has ended."""
        return self.commands.last_result

    @property
    def depth_map(self) -> DepthMap:
        """The cyclopean map, over all explorations."""
        return self.publisher.depth_map

    @property
    def recoveries(self) -> deque[float]:
        """How long each recovery took [s]."""
        return self.recovery.durations

    def status_line(self) -> str:
        return self.state.status_line()

    # ---- the commands (on Zenoh threads), as the bus calls them --------------------------
    def cmd_fixate(self, payload: dict[str, Any]) -> Future:
        return self.commands.fixate(payload)

    def cmd_explore(self, payload: dict[str, Any]) -> dict[str, Any]:
        return self.commands.explore(payload)

    def cmd_move(self, payload: dict[str, Any]) -> Future | dict[str, Any]:
        return self.commands.move(payload)

    def cmd_stop(self, payload: dict[str, Any]) -> dict[str, Any]:
        return self.commands.stop(payload)

    def cmd_home(self, payload: dict[str, Any]) -> Future:
        return self.commands.home(payload)

    def cmd_status(self, payload: dict[str, Any]) -> dict[str, Any]:
        return self.commands.status(payload)

    def submit_explore(self, azimuth: tuple[float, float], elevation: tuple[float, float]) -> Job:
        return self.commands.submit_explore(azimuth, elevation)

    # ---- lifecycle -------------------------------------------------------------------------
    def run(self) -> int:
        """Serve until :meth:`shutdown` (or, with ``once``, one exploration). Exit status;
        on failure :attr:`error` says why in one line (the caller reports it)."""
        previous_hook = threading.excepthook
        threading.excepthook = self._thread_died
        # This thread is the control thread: on a simulated clock shared by threads, time
        # leaps only while it waits (from before the supervisor starts to after it ends).
        with joined(self.clock):
            self.supervisor.start()
            try:
                return self._run()
            except Cancelled:
                return 0                       # shut down while starting
            except Exception as err:           # the axes are stopped below all the same
                self.error = failure(err, self.config)
                return 1
            finally:
                self._stop()
                threading.excepthook = previous_hook

    def _run(self) -> int:
        """Start, then serve; the exit status."""
        self._start()
        if self.once and self.explorer is None:
            self.error = 'cannot explore: no cameras (cameras.backend = "none")'
            return 1
        if self.explorer is not None and (self.once or self.config.daemon.explore_on_start):
            self._explore_on_start()
        self.recovery.resets_known()
        self.ready.set()
        self.notifier.ready(self.status_line())
        self._serve()
        return 0

    def _serve(self) -> None:
        """The control thread's loop: recover from a fault, run the next job, or check the
        link while idle."""
        while not self.stopping.is_set():
            self.state.beat()
            if self.recovery.needed():
                with leaping(self.clock):
                    self.recovery.recover()
                continue
            job = self.jobs.next(timeout_s=0.1)
            if job is None:
                self.recovery.check_link()
                continue
            with leaping(self.clock):       # simulated time leaps over the job's waits
                self.jobs.run(job)
            if self.once and job.kind == "explore":
                break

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
            safe_stop(self.motion)

    def _start(self) -> None:
        """Open everything that can fail without moving the head — the files, the bus, the
        controller (identified, not yet moved), the cameras — and only then home: a daemon
        that cannot serve must not have moved the head. Commands that come meanwhile are
        refused with the reason (:meth:`Commands.until_ready`); the state is published
        from the time the controller answers."""
        self._open_bus()
        self._open_head()
        self.publisher.start()
        assert self.motion is not None
        self.motion.activate()
        self.state.set_mode(Mode.HOMING)
        try:
            with leaping(self.clock):
                home(self.state)
        except Cancelled:
            if self.stopping.is_set():
                raise
            safe_stop(self.motion)          # an axis that started homing holds
            log.warning("homing stopped by a stop command: the head is not homed; send home")
        self.state.set_mode(Mode.IDLE)

    def _open_bus(self) -> None:
        """The bus, open and serving the commands (refused until the head is homed)."""
        z = self.config.zenoh
        password = read_secret(z.password_file, "zenoh.password_file") if z.password_file else ""
        connect = connect_endpoints(z.connect, self.config.ros2)
        self.state.bus = Bus(self.head, BusSettings(z.mode, z.listen, connect,
                                                    users_file=z.users_file,
                                                    operators=z.operators, routers=z.routers,
                                                    **ros2_access(self.config.ros2),
                                                    user=z.user, password=password))
        self.state.bus.open()
        handlers = {"fixate": self.cmd_fixate, "explore": self.cmd_explore,
                    "move": self.cmd_move, "stop": self.cmd_stop, "home": self.cmd_home,
                    "status": self.cmd_status, "map": self.publisher.map_reply}
        self.state.bus.serve({name: self.commands.until_ready(name, handler)
                              for name, handler in handlers.items()})

    def _open_head(self) -> None:
        """The head (:func:`headd.assembly.assemble`: the controller identified, not
        moved, the cameras), its images tapped for the bus, and the explorer."""
        given_motion, given_cameras = self._given
        head = assemble(self.config, motion=given_motion, cameras=given_cameras,
                        clock=self.clock)
        self.state.motion = head.motion
        assert self.bus is not None
        self.state.ros2, ros2_images = open_ros2(self.config.ros2, self.bus, self.model,
                                                 head.cameras, self.clock, self._latest_readings)
        frame_joints = self.publisher.frame_joints = FrameJoints()
        headd_images = camera_images(self.config.cameras, self.bus, self.head, frame_joints,
                                     self._latest_readings, self.clock)
        # One feed around the cameras, for the ROS 2 node's images and headd's alike.
        sinks = [sink for sink in (ros2_images, *headd_images) if sink is not None]
        head.cameras = self.state.cameras = tap(head.cameras, sinks, self.config.cameras.fps)
        head.open()
        # One camera (a UniSight's) is seen, not verged with. Fixations and depth work
        # in the head calibration's true angles (homing, stops and the published state in
        # the encoders' readings); the simulator's true depth is carried in the samples.
        if self.cameras is not None and self.cameras.sides == SIDES:
            region = ExploreSettings(azimuth=self.config.daemon.azimuth,
                                     elevation=self.config.daemon.elevation)
            p = self.publisher
            self.state.explorer = Explorer(head.aiming, self.cameras, head.model, head.clock,
                                           region, truth=head.truth, on_point=p.on_point,
                                           on_cycle=p.on_cycle, on_view=p.on_view,
                                           cancel=self.cancel)

    def _latest_readings(self) -> dict[str, float]:
        """The axes' positions as last read (encoder readings)."""
        motion = self.motion
        return {} if motion is None else {n: s.position_deg
                                          for n, s in motion.last_state.items()}

    def _stop(self) -> None:
        """The start in reverse, the axes first; each part closed even if one before fails."""
        self.stopping.set()
        self.cancel.set()
        # A daemon that never reached the head says only why (the caller's one line).
        said = self.mode is not Mode.STARTING
        self.state.set_mode(Mode.STOPPING)
        if said:
            log.info("shutting down: stopping the axes, then closing")
        self.notifier.stopping(self.status_line())
        if self.motion is not None and self.motion.is_open:
            safe_stop(self.motion)                  # the axes first
        self.publisher.join(timeout_s=1.0)
        self.supervisor.join(timeout_s=1.0)
        self.jobs.drain()                           # nothing queued is left hanging
        close_all((self.cameras, self.bus, self.motion))     # the image feed asks the bus
        self.state.set_mode(Mode.STOPPED)
        if said:
            log.info("stopped after %.0f s: %d depth points, %d recoveries",
                     self.clock.monotonic() - self.state.started, self.points_measured,
                     self.recovery_stats.recoveries)
        self.notifier.close()
