"""``headd run``: the daemon (DESIGN §10).

It starts in a fixed order — config (already validated), drivers, vision and control,
bus — and stops in reverse in ``finally``, the axes stopped first. Commands arrive on
Zenoh threads and become jobs for the one control thread; ``stop`` acts at once.
"""

from __future__ import annotations

import itertools
import logging
import queue
from collections import deque
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any

from drivers.clock import WALL_CLOCK
from drivers.errors import HeadError
from drivers.interface import MotionController, StereoCamera
from headd.bus import Bus, BusSettings
from headd.config import Config
from headd.control import saccade
from headd.depth import DepthMap, vergence_sigma_mm
from headd.explorer import (Cancelled, DepthPoint, Explorer, ExploreResult, ExploreSettings,
                            FixationFailed)
from headd.hardware import make_cameras, make_motion
from headd.messages import (CommandError, depth_map_message, depth_point_message,
                            state_message, validate_empty, validate_explore, validate_fixate,
                            vergence_message)
from drivers.kinematics import direction_of

log = logging.getLogger(__name__)


@dataclass
class Job:
    id: int
    kind: str
    run: Callable[[], Any]
    future: Future = field(default_factory=Future)


class Daemon:
    def __init__(self, config: Config, *, once: bool = False) -> None:
        self.config = config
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
        self.mode = "starting"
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

    # ---- lifecycle -------------------------------------------------------------------------
    def run(self) -> int:
        """Serve until :meth:`shutdown` (or, with ``once``, one exploration). Exit status."""
        try:
            self._start()
            if self.once and self.explorer is None:
                self.error = 'cannot explore: no cameras (cameras.backend = "none")'
                return 1
            if self.explorer is not None and (self.once or self.config.daemon.explore_on_start):
                self.submit_explore(self.config.daemon.azimuth, self.config.daemon.elevation)
            self.ready.set()
            while not self.stopping.is_set():
                try:
                    job = self.jobs.get(timeout=0.1)
                except queue.Empty:
                    continue
                self._run_job(job)
                if self.once and job.kind == "explore":
                    break
            return 0
        except Cancelled:
            return 0                       # shut down while starting
        except HeadError as err:
            self.error = str(err)
            log.error("%s", err)
            return 1
        finally:
            self._stop()

    def shutdown(self) -> None:
        """From a signal handler or another thread: stop what runs, then exit."""
        self.cancel.set()
        self.stopping.set()

    def _start(self) -> None:
        self.motion = make_motion(self.config, WALL_CLOCK)
        self.motion.open()
        self.motion.activate()
        self.mode = "homing"
        self._home()
        self.cameras = make_cameras(self.config, self.motion, WALL_CLOCK)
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
        self.bus = Bus(self.head, BusSettings(self.config.zenoh.mode, self.config.zenoh.listen,
                                              self.config.zenoh.connect))
        self.bus.open()
        self.bus.serve({"fixate": self.cmd_fixate, "explore": self.cmd_explore,
                        "stop": self.cmd_stop, "home": self.cmd_home,
                        "status": self.cmd_status})
        self._publisher = threading.Thread(target=self._publish_state, name="headd-state",
                                           daemon=True)
        self._publisher.start()
        self.mode = "idle"

    def _home(self, timeout_s: float = 60.0) -> dict[str, Any]:
        """Home every axis and wait, giving up at once on ``stop`` or shutdown (the caller
        stops the axes: a failed job, or the daemon's own stop)."""
        motion = self.motion
        assert motion is not None

        def check() -> None:
            if self.cancel.is_set() or self.stopping.is_set():
                raise Cancelled("homing stopped")

        motion.home()
        return motion.wait_homed(timeout_s=timeout_s, check=check)

    def _stop(self) -> None:
        self.stopping.set()
        self.cancel.set()
        if self.motion is not None and self.motion.is_open:
            try:
                self.motion.stop()                  # the axes first
            except HeadError as err:
                log.error("could not stop the axes: %s", err)
        if self._publisher is not None:
            self._publisher.join(timeout=1.0)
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

    # ---- jobs ------------------------------------------------------------------------------
    def _submit(self, kind: str, run: Callable[[], Any]) -> Job:
        with self._lock:
            if self.stopping.is_set():
                raise CommandError(f"{kind}: the daemon is stopping")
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
        try:
            if self.cancel.is_set() or self.stopping.is_set():
                raise Cancelled("stopped before it started")
            job.future.set_result(job.run())
        except Exception as err:
            ending = "stopped" if isinstance(err, Cancelled) else "failed"
            reason = str(err)
            if not isinstance(err, (Cancelled, FixationFailed, HeadError)):
                log.exception("%s failed", job.kind)    # a bug: say so, and stop anyway
                reason = f"internal error: {err}"
            elif isinstance(err, HeadError):
                log.error("%s failed: %s", job.kind, err)
            self._safe_stop()          # never leave the motors moving after a failure
            job.future.set_exception(CommandError(f"{job.kind}: {reason}"))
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

    def _safe_stop(self) -> None:
        try:
            assert self.motion is not None
            self.motion.stop()
        except HeadError as err:
            log.error("could not stop the axes: %s", err)

    def submit_explore(self, azimuth: tuple[float, float], elevation: tuple[float, float]) -> Job:
        if self.explorer is None:
            raise CommandError('explore: no cameras configured (cameras.backend = "none")')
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
        validate_empty("stop", payload)
        was = self.mode
        self.cancel.set()
        assert self.motion is not None
        self.motion.stop()
        return {"stopped": True, "was": was}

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
        assert self.motion is not None
        job = self.current
        return {"head": self.head, "mode": self.mode, "uptime_s": round(time.monotonic()
                                                                        - self.started, 3),
                "job": None if job is None else {"id": job.id, "kind": job.kind},
                "points": self.points_measured,
                "controller": self.motion.info.to_json() if self.motion.info else None,
                "axes": {n: s.to_json() for n, s in self.motion.last_state.items()},
                "bus": {"sent": self.bus.sent if self.bus else 0,
                        "dropped": self.bus.dropped if self.bus else 0}}

    # ---- publishing --------------------------------------------------------------------------
    def _point_message(self, point: DepthPoint) -> dict[str, Any]:
        res = min(self.model.axes["left_vergence"].resolution_deg,
                  self.model.axes["right_vergence"].resolution_deg)
        sigma = vergence_sigma_mm(point.z_mm, self.model.geometry.baseline_mm, res)
        return depth_point_message(self.head, point, sigma, self.current.id
                                   if self.current else None)

    def _on_point(self, point: DepthPoint) -> None:
        self.points.append(point)
        self.points_measured += 1
        self.depth_map.add(point.azimuth_deg, point.elevation_deg, point.z_mm)
        if self.bus is not None:
            self.bus.publish("depth/point", self._point_message(point))
            self._publish_map("running")

    def _on_cycle(self, step: Any) -> None:
        if self.bus is not None:
            self.bus.publish("vergence", vergence_message(self.head, step.level, step.dc_px,
                                                          step.delta_deg, step.converged))

    def _on_view(self, done: int, total: int) -> None:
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
                # While a job runs, its own reads keep the state fresh: do not add a read.
                states = self.motion.last_state if self.current else self.motion.read_state()
                if self.bus is not None and states:
                    self.bus.publish("state", state_message(self.head, states, self.mode))
            except HeadError as err:
                log.warning("state read failed: %s", err)
            except Exception:              # the state must keep coming: log, go on
                log.exception("state publication failed")
            next_t += period
            self.stopping.wait(max(0.0, next_t - time.monotonic()))
