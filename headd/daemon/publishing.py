"""What the daemon publishes (docs/messages.md): the state, at ``daemon.state_rate_hz`` on a
thread of its own and at once on a fault; each depth point, the depth map and the
vergence cycles as the explorer measures them (on the control thread); the cameras'
images are :mod:`headd.daemon.images`'s, with each cycle's joints kept here for them.
With ROS 2, the state thread also sends the daemon's health to ``/diagnostics`` once a
second (or at the state rate, if that is slower)."""

from __future__ import annotations

import logging
import math
import threading
from typing import Any

from headd.bus.messages import (
    depth_map_message,
    depth_point_message,
    state_message,
    validate_empty,
    vergence_message,
)
from headd.control import LoopCycle
from headd.daemon.images import FrameJoints
from headd.daemon.state import DaemonState
from headd.depth import DepthMap, vergence_sigma_mm
from headd.drivers.clock import wall_time
from headd.drivers.errors import HeadError, is_link_error
from headd.drivers.interface import AxisState
from headd.drivers.model import HeadModel
from headd.explorer import DepthPoint
from headd.ros2.diagnostics import Health
from headd.skew import last_skew_s, pair_report

log = logging.getLogger(__name__)
DIAGNOSTICS_PERIOD_S = 1.0


class Publisher:
    """The daemon's messages. The explorer's callbacks (``on_point``, ``on_cycle``,
    ``on_view``) show that the control thread is alive."""

    def __init__(self, state: DaemonState, model: HeadModel, state_rate_hz: float) -> None:
        self._state = state
        self._model = model
        self._period_s = 1.0 / state_rate_hz
        self.depth_map = DepthMap()      # the cyclopean map, over all explorations
        self._views = (0, 0)             # views of the running exploration: done, total
        self._last_map: dict[str, Any] | None = None     # the map as last published
        # Each cycle's joints, for its frame's images: only when they are published.
        self.frame_joints: FrameJoints | None = None
        self._thread: threading.Thread | None = None

    # ---- the state ---------------------------------------------------------------------------
    def start(self) -> None:
        """The state thread, from the time the controller answers."""
        self._thread = threading.Thread(target=self._publish_state, name="headd-state",
                                        daemon=True)
        self._thread.start()

    def join(self, timeout_s: float) -> None:
        if self._thread is not None:
            self._thread.join(timeout=timeout_s)

    def publish_fault_state(self) -> None:
        """The state at once, with the fault (or the stall) it is in."""
        state = self._state
        if state.bus is not None and state.motion is not None:
            state.bus.publish("state", self._state_message(state.motion.last_state))

    def _publish_state(self) -> None:
        state = self._state
        clock = state.clock
        next_t = diagnostics_due = clock.monotonic()
        while not state.stopping.is_set():
            try:
                assert state.motion is not None
                fault = state.fault or state.stalled
                # While a job runs, its own reads keep the state fresh: do not add a read;
                # nor while the control thread recovers the link (the last state is sent).
                states = (state.motion.last_state if state.current or fault
                          or state.link_suspect else state.motion.read_state())
                if state.bus is not None and states:
                    message = self._state_message(states)
                    state.bus.publish("state", message)
                    if state.ros2 is not None:
                        state.ros2.joints(states, message["t"])
                        if clock.monotonic() >= diagnostics_due:
                            diagnostics_due = clock.monotonic() + DIAGNOSTICS_PERIOD_S
                            state.ros2.diagnostics(self.health(), message["t"])
            except HeadError as err:
                log.warning("state read failed: %s", err)
                if is_link_error(err):
                    state.suspect(err)
            except Exception:              # the state must keep coming: log, go on
                log.exception("state publication failed")
            # A period missed (a busy machine, or a leap of simulated time) is skipped,
            # not made up in a burst.
            next_t = max(next_t + self._period_s, clock.monotonic())
            clock.wait(state.stopping, next_t - clock.monotonic())

    def health(self) -> Health:
        """The daemon's health as ``status`` reports it, for ``/diagnostics``."""
        state = self._state
        motion, cameras = state.motion, state.cameras
        return Health(t_mono=state.clock.monotonic(), mode=state.mode.value,
                      fault=state.fault.to_json() if state.fault else None,
                      stalled=state.stalled.to_json() if state.stalled else None,
                      link_suspect=state.link_suspect,
                      controller=motion.info.to_json() if motion and motion.info else None,
                      recovery=state.recovery_stats.to_json(), cameras=pair_report(cameras),
                      sides=getattr(cameras, "sides", ()))

    def _state_message(self, states: dict[str, AxisState]) -> dict[str, Any]:
        state = self._state
        fault = state.fault or state.stalled
        return state_message(state.head, states, state.mode.value,
                             fault.to_json() if fault else None, last_skew_s(state.cameras))

    # ---- what the explorer measures ------------------------------------------------------
    def point_message(self, point: DepthPoint) -> dict[str, Any]:
        axes = self._model.axes
        res = min(axes["left_vergence"].resolution_deg, axes["right_vergence"].resolution_deg)
        sigma = vergence_sigma_mm(point.z_mm, self._model.geometry.baseline_mm, res)
        job = self._state.current
        return depth_point_message(self._state.head, point, sigma, job.id if job else None)

    def on_point(self, point: DepthPoint) -> None:
        state = self._state
        state.beat()
        state.points_measured += 1
        self.depth_map.add(point.azimuth_deg, point.elevation_deg, point.z_mm)
        if state.bus is not None:
            message = self.point_message(point)
            state.bus.publish("depth/point", message)
            self.publish_map("running")
            if state.ros2 is not None:     # the point as published, to the same digits
                try:
                    state.ros2.depth_point(message["azimuth_deg"], message["elevation_deg"],
                                           message["z_mm"], message["t"])
                    state.ros2.depth_map(self.depth_map, message["t"])
                except Exception:          # ROS 2's copy must not cost the measurement
                    log.exception("publishing the depth point on ROS 2 failed")

    def on_cycle(self, cycle: LoopCycle) -> None:
        state = self._state
        state.beat()
        # The explorer's angles are true ones with a head calibration: as readings.
        to_readings = getattr(state.explorer.motion if state.explorer else None,
                              "to_readings", dict)
        readings = to_readings(cycle.joints)
        if self.frame_joints is not None and not math.isnan(cycle.exposure_s):
            self.frame_joints.add(cycle.exposure_s, readings)
        if state.bus is not None:
            step = cycle.step
            exposure = (None if math.isnan(cycle.exposure_s)
                        else wall_time(cycle.exposure_s, state.clock))
            state.bus.publish("vergence", vergence_message(
                state.head, step.level, step.dc_px, step.delta_deg, step.converged,
                readings, exposure))

    def on_view(self, done: int, total: int) -> None:
        self._state.beat()
        self._views = (done, total)
        self.publish_map("running")

    def new_job(self) -> None:
        """A job starts: no views of it done yet."""
        self._views = (0, 0)

    def publish_map(self, status: str, *, outcome: str | None = None,
                    job_id: int | None = None) -> None:
        state = self._state
        if state.bus is None or state.explorer is None:
            return
        done, total = self._views
        job = job_id if job_id is not None else (state.current.id if state.current else None)
        message = depth_map_message(state.head, self.depth_map, job, status, done, total)
        if outcome is not None:
            message["outcome"] = outcome
        self._last_map = message
        state.bus.publish("depth/map", message)

    def map_reply(self, payload: dict[str, Any]) -> dict[str, Any]:
        """``cmd/map``'s reply: the map as last published (made on the control thread, so
        whole), or an empty one before any: what a client that comes late is told."""
        validate_empty("map", payload)
        last = self._last_map
        return {"map": last if last is not None else depth_map_message(
            self._state.head, DepthMap(), None, "empty", 0, 0)}
