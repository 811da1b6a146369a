"""The daemon's commands, on Zenoh's threads: one handler each (docs/messages.md). ``stop``
acts at once; ``fixate``, ``explore``, ``move`` and ``home`` become jobs for the control
thread;
until the head is homed, all but ``status`` and ``stop`` are refused with the reason."""

from __future__ import annotations

import threading
from collections.abc import Callable
from concurrent.futures import Future
from functools import partial
from typing import Any

from headd.bus.messages import (
    CommandError,
    MoveRequest,
    check_speed_floor,
    require_axes,
    validate_empty,
    validate_explore,
    validate_fixate,
    validate_move,
    validate_stop,
)
from headd.calibration.camera import calibration_status
from headd.config import Config
from headd.control import saccade
from headd.control.history import move_seconds
from headd.control.loop import check_cancel
from headd.daemon.axes import home, require_homed
from headd.daemon.jobs import Jobs, Replan, Superseded
from headd.daemon.publishing import Publisher
from headd.daemon.state import DaemonState, Job
from headd.drivers.errors import HeadError, LimitError, is_link_error
from headd.drivers.interface import check_soft_limit, clamped_to_soft_limits
from headd.drivers.kinematics import direction_of
from headd.drivers.model import AXIS_NAMES, FIXED_DEG
from headd.explorer import ExploreResult, ExploreSettings
from headd.skew import pair_report

Handler = Callable[[dict[str, Any]], Any]


def not_stopped(job_id: int, state: DaemonState) -> dict[str, Any]:
    """The reply to a stop of job ``job_id`` when that job is not the daemon's."""
    current = state.current
    now = "no job" if current is None else f"{current.kind} job {current.id}"
    return {"stopped": False, "was": state.mode.value, "sent": False, "pending": False,
            "note": f"job {job_id} is not queued or running (the daemon has {now}): "
                    "nothing stopped"}


class Commands:
    """The handlers. ``last_result`` is the last exploration's, once it has ended."""

    def __init__(self, state: DaemonState, config: Config, jobs: Jobs,
                 publisher: Publisher) -> None:
        self._state = state
        self._config = config
        self._model = config.model
        self._jobs = jobs
        self._publisher = publisher
        self._planning = threading.Lock()
        self.last_result: ExploreResult | None = None

    def until_ready(self, name: str, handler: Handler) -> Handler:
        """``handler``, refusing its command with the reason until the head is homed and
        serving; ``status``, ``map`` and ``stop`` are taken at any time. A stop before the
        controller is open keeps the head from homing at all."""
        state = self._state

        def gate(payload: dict[str, Any]) -> Any:
            if not state.ready.is_set():
                if name == "stop" and (state.motion is None or not state.motion.is_open):
                    if validate_stop(payload) is not None:
                        return not_stopped(payload["job"], state)
                    state.cancel.set()           # seen by the homing to come: no HM at all
                    return {"stopped": True, "was": state.mode.value}
                if name not in ("stop", "status", "map"):
                    raise CommandError(f"{name}: the daemon is starting "
                                       f"({state.status_line()}); try again when it is idle")
            return handler(payload)
        return gate

    def fixate(self, payload: dict[str, Any]) -> Future:
        """Verge on the direction and measure it; a head without vergence (a UniSight)
        aims there instead, with no depth."""
        model = self._model
        az, el = validate_fixate(payload, model)
        motion = self._state.motion
        assert motion is not None
        if model.missing("left_vergence", "right_vergence"):
            require_axes("fixate", model, ("pan", "tilt"), "it aims the head or verges")
            require_homed(motion, "fixate")
            return self._jobs.submit("fixate", lambda: self._aim(az, el)).future
        explorer = self._state.explorer
        if explorer is None:
            raise CommandError('fixate: no cameras configured (cameras.backend = "none"): '
                               "a vergence needs both")
        require_homed(motion, "fixate")
        joints = {n: s.position_deg for n, s in motion.last_state.items()}
        if saccade(model, joints, direction_of(az, el)) is None:
            raise CommandError(f"fixate: no saccade to azimuth {az:g}, elevation {el:g} "
                               "within the soft limits")
        publisher = self._publisher
        pan = model.axes.get("pan")
        view_deg = clamped_to_soft_limits(pan, az) if pan else FIXED_DEG

        def run() -> dict[str, Any]:
            # From a known start, as each exploration view: the head turned to the target,
            # both cameras verged at the start distance.
            explorer.look(view_deg)
            point = explorer.fixate(direction_of(az, el))
            publisher.on_point(point)
            return {"point": publisher.point_message(point)}

        return self._jobs.submit("fixate", run).future

    def _aim(self, azimuth_deg: float, elevation_deg: float) -> dict[str, Any]:
        """On the control thread: a head without vergence turns to the direction (its
        camera, if any, on the pan and tilt axes' crossing, looks there)."""
        reply = self._run_move({"pan": azimuth_deg, "tilt": elevation_deg}, None)
        return {"aimed": {"azimuth_deg": azimuth_deg, "elevation_deg": elevation_deg},
                **reply}

    def explore(self, payload: dict[str, Any]) -> dict[str, Any]:
        region = self._config.daemon.azimuth, self._config.daemon.elevation
        az, el = validate_explore(payload, self._model, region)
        job = self.submit_explore(az, el)
        return {"accepted": True, "job": job.id, "azimuth": list(az), "elevation": list(el)}

    def submit_explore(self, azimuth: tuple[float, float],
                       elevation: tuple[float, float]) -> Job:
        require_axes("explore", self._model, AXIS_NAMES, "an exploration turns the head to "
                     "views and verges on each point")
        explorer = self._state.explorer
        if explorer is None:
            raise CommandError('explore: no cameras configured (cameras.backend = "none")')
        assert self._state.motion is not None
        require_homed(self._state.motion, "explore")

        def run() -> ExploreResult:
            explorer.settings = ExploreSettings(azimuth=azimuth, elevation=elevation)
            self.last_result = None
            result = explorer.explore()
            self.last_result = result
            return result

        return self._jobs.submit("explore", run)

    def move(self, payload: dict[str, Any]) -> Future | dict[str, Any]:
        """Some axes to angles (or by offsets), each checked against its soft limits before
        anything moves. A move takes over from a move queued or running (a jog's keys come
        faster than its steps end): that one ends, the axes are sent on to the new targets
        without a stop, and relative offsets count from its targets."""
        request = validate_move(payload, self._model)
        motion = self._state.motion
        assert motion is not None
        require_homed(motion, "move")
        # One move planned at a time: its offsets count from the move it takes over from,
        # and no other may take over from that one meanwhile.
        with self._planning:
            for _ in range(3):
                older = self._jobs.supersedable("move")
                heading = older.targets if older else {}
                # The axes the older move sends are part of this one: retargeted or not,
                # it ends when they are all there.
                targets = {**heading, **self._move_targets(request, heading)}
                check_speed_floor(request.speed, targets, self._model)   # all it sends
                try:
                    job = self._jobs.submit("move", partial(self._run_move, targets,
                                                            request.speed),
                                            supersede=True, planned_from=older,
                                            targets=targets)
                    break
                except Replan:          # it ended meanwhile: plan from where it left them
                    continue
            else:
                raise CommandError("move: the moves it would take over from kept ending; "
                                   "send it again")
        if request.wait:
            return job.future
        return {"accepted": True, "job": job.id, "targets_deg": targets}

    def _move_targets(self, request: MoveRequest, heading: dict[str, float]) -> dict[str, float]:
        """The request's targets. A relative offset counts from where the axis is being
        sent: ``heading`` (the targets of the move it takes over from), or where it was
        last sent if it has not been stopped since (so that steps add up exactly, not by
        the encoder's rounding of each), or else from where it is."""
        motion = self._state.motion
        assert motion is not None
        now = {n: s.position_deg for n, s in motion.last_state.items()}
        sent = {**now, **motion.commanded, **heading}
        targets = {}
        for name, value in request.axes.items():
            base = sent[name]
            target = base + value if request.relative else value
            try:
                targets[name] = check_soft_limit(self._model.axes[name], target)
            except LimitError as err:
                by = f" (from {base:.10g} by {value:+.10g})" if request.relative else ""
                raise CommandError(f"move: {err}{by}") from None
        return targets

    def _run_move(self, targets: dict[str, float], speed: float | None) -> dict[str, Any]:
        """On the control thread: the move, its wait (a stop ends it), the speeds back."""
        state, model = self._state, self._model
        motion = state.motion
        assert motion is not None
        fraction = speed or 1.0
        start = {n: s.position_deg for n, s in motion.last_state.items()}
        longest = max(move_seconds(model.axes[n], t - start[n]) for n, t in targets.items())
        # Set whatever the speed: a move it took over from may have left its own.
        motion.set_speed({n: fraction * model.axes[n].speed_deg_s for n in targets})

        def check() -> None:
            check_cancel(state.cancel)
            self._jobs.check_superseded()

        superseded = False
        try:
            motion.move(targets, check=check)      # not sent after a stop that came first
            motion.wait_in_position(list(targets), timeout_s=2.0 + 2.0 * longest / fraction,
                                    check=check)
        except Superseded:
            superseded = True       # the next move sets its speed: none in between
            raise
        finally:
            if speed is not None and not superseded:
                motion.set_speed({n: model.axes[n].speed_deg_s for n in targets})
        states = motion.read_state()
        return {"axes": {n: states[n].to_json() for n in targets}}

    def stop(self, payload: dict[str, Any]) -> dict[str, Any]:
        """Cancel the job and stop the axes (with ``job``, only if that job is the one
        queued or running). While the link is down or untrustworthy the stop is kept:
        sent first when the link is back, and the head is not re-homed."""
        only = validate_stop(payload)
        state = self._state
        was = state.mode.value
        if not self._jobs.cancel(only):
            return not_stopped(only, state)
        motion = state.motion
        assert motion is not None
        fault = state.fault
        why = "the link to the controller is down"
        if motion.is_open:
            try:
                motion.stop()
            except HeadError as err:
                if fault is None and not is_link_error(err):
                    raise CommandError(f"stop: the controller did not take the stop ({err}); "
                                       "the running job is cancelled") from err
                state.suspect(err)
                why = str(err)
            else:
                state.stop_pending.clear()
                reply = {"stopped": True, "was": was, "sent": True, "pending": False}
                if fault is not None:
                    reply["note"] = (f"recovering from a fault ({fault.reason}): the head is "
                                     "not re-homed; if it needs it, send home when idle")
                return reply
        state.stop_pending.set()
        return {"stopped": True, "was": was, "sent": False, "pending": True,
                "note": f"the controller cannot take the stop now ({why}): it is sent first "
                        "when the link is back, and the head is not re-homed; send home when "
                        "it is idle"}

    def home(self, payload: dict[str, Any]) -> Future:
        validate_empty("home", payload)
        state = self._state
        assert state.motion is not None

        def run() -> dict[str, Any]:
            states = home(state)
            return {"axes": {n: s.to_json() for n, s in states.items()}}

        return self._jobs.submit("home", run).future

    def status(self, payload: dict[str, Any]) -> dict[str, Any]:
        validate_empty("status", payload)
        state = self._state
        motion = state.motion                 # None while the daemon starts
        job = state.current
        fault, stalled = state.fault, state.stalled
        return {"head": state.head, "mode": state.mode.value,
                "uptime_s": round(state.clock.monotonic() - state.started, 3),
                "job": None if job is None else {"id": job.id, "kind": job.kind},
                "last_job": self._jobs.last_id,
                "points": state.points_measured,
                "controller": motion.info.to_json() if motion and motion.info else None,
                "axes": {n: s.to_json() for n, s in motion.last_state.items()} if motion
                else {},
                "limits_deg": {n: [a.min_deg, a.max_deg] for n, a in self._model.axes.items()},
                "fault": None if fault is None else fault.to_json(),
                "stalled": None if stalled is None else stalled.to_json(),
                "recovery": state.recovery_stats.to_json(),
                "cameras": pair_report(state.cameras),
                "calibration": calibration_status(state.cameras),
                "bus": {key: getattr(state.bus, key, 0)
                        for key in ("sent", "dropped", "commands", "refused")}}
