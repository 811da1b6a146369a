"""The driver interface: a motion controller and a stereo camera.

One small abstract base per device role (after python-can's ``BusABC``): the
base owns the shared logic — lifecycle, axis names, soft limits, homing state,
waiting — and a backend fills in a handful of private ``_methods`` that speak
its protocol in counts. Lifecycle (after ros2_control): ``open()`` allows
reading, ``activate()`` allows motion; ``stop()`` and ``kill()`` are allowed
whenever the device is open, because they are how faults are handled.
"""

from __future__ import annotations

import abc
import logging
import math
import threading
from collections.abc import Callable, Iterable, Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from headd.drivers.clock import WALL_CLOCK, Clock
from headd.drivers.errors import (
    FaultError,
    HeadError,
    HeadTimeoutError,
    ImplausibleStateError,
    LimitError,
    NotConfiguredError,
)
from headd.drivers.model import (
    DEFAULT_POSITION_MARGIN_DEG,
    SIDES,
    AxisSpec,
    HeadModel,
    unknown_axis,
)

log = logging.getLogger(__name__)

# A real axis may briefly run a little over its configured speed (a servo's overshoot).
_SPEED_TOLERANCE = 1.25


@dataclass(frozen=True)
class AxisState:
    """One axis as read in one transaction, in degrees."""

    position_deg: float
    velocity_deg_s: float
    in_position: bool
    homed: bool
    enabled: bool                  # amplifier on, loop closed
    negative_limit: bool = False
    positive_limit: bool = False
    fault: bool = False            # fatal following error, alarm
    fault_reason: str | None = None

    @property
    def limit(self) -> str | None:
        if self.negative_limit:
            return "negative"
        if self.positive_limit:
            return "positive"
        return None

    def to_json(self) -> dict[str, Any]:
        return {
            "position_deg": self.position_deg,
            "velocity_deg_s": self.velocity_deg_s,
            "in_position": self.in_position,
            "homed": self.homed,
            "enabled": self.enabled,
            "limit": self.limit,
            "fault": self.fault,
            "fault_reason": self.fault_reason,
        }


def fault_reason(fatal_following_error: bool, negative_limit: bool,
                 positive_limit: bool) -> str | None:
    """What a state read says is wrong with an axis, in words, or None."""
    if fatal_following_error:
        return "fatal following error"
    if negative_limit or positive_limit:
        return "limit switch"
    return None


@dataclass(frozen=True)
class ControllerInfo:
    backend: str
    model: str
    version: str
    port: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


class MotionController(abc.ABC):
    """A four-axis motion controller. Angles in degrees, speeds in deg/s."""

    backend_name: str = "abstract"

    def __init__(self, model: HeadModel, *, clock: Clock = WALL_CLOCK,
                 position_margin_deg: float = DEFAULT_POSITION_MARGIN_DEG) -> None:
        self.model = model
        self.clock = clock
        self.position_margin_deg = position_margin_deg
        self.info: ControllerInfo | None = None
        self.resets_detected = 0
        self.last_read_s: float | None = None    # clock time of the last good state read
        self._read_began: dict[str, float] = {}   # when each axis's last good read was sent
        self._lock = threading.RLock()
        self._open = False
        self._active = False
        self._last_state: dict[str, AxisState] = {}
        self._commanded: dict[str, float] = {}
        self._homing: set[str] = set()      # homing asked for: its lost flag is no reset

    # ---- backend hooks (counts inside) -------------------------------------------------
    @abc.abstractmethod
    def _open_device(self) -> ControllerInfo: ...

    @abc.abstractmethod
    def _close_device(self) -> None: ...

    @abc.abstractmethod
    def _read_states(self) -> dict[str, AxisState]: ...

    def _read_axis_states(self, axes: list[AxisSpec]) -> dict[str, AxisState]:
        """Only ``axes``, in one transaction; by default a full read, cut down. A backend
        whose line is slow reads only what is asked (a vergence cycle needs one axis)."""
        states = self._read_states()
        return {a.name: states[a.name] for a in axes}

    @abc.abstractmethod
    def _move_absolute(self, targets: dict[AxisSpec, float]) -> None:
        """Move to ``targets`` (degrees, already checked), in one transaction where possible."""

    @abc.abstractmethod
    def _set_speeds(self, speeds: dict[AxisSpec, float]) -> None: ...

    @abc.abstractmethod
    def _set_accelerations(self, accels: dict[AxisSpec, float]) -> None: ...

    @abc.abstractmethod
    def _home_axes(self, axes: list[AxisSpec]) -> None: ...

    @abc.abstractmethod
    def _stop_axes(self, axes: list[AxisSpec]) -> None:
        """Decelerate and hold position (closes the loop of a killed axis)."""

    @abc.abstractmethod
    def _kill_axes(self, axes: list[AxisSpec]) -> None:
        """Amplifiers off, at once."""

    # ---- lifecycle ---------------------------------------------------------------------
    @property
    def is_open(self) -> bool:
        return self._open

    @property
    def is_active(self) -> bool:
        return self._active

    def open(self) -> ControllerInfo:
        """Connect and identify the controller; reading is allowed afterwards."""
        with self._lock:
            if self._open:
                assert self.info is not None
                return self.info
            self.info = self._open_device()
            self._open = True
            try:
                self.read_state()
            except BaseException:
                self.close()
                raise
            return self.info

    def activate(self) -> None:
        """Allow motion: close the loops (holding position) and set the configured
        speeds and accelerations."""
        with self._lock:
            self._require_open()
            axes = list(self.model.axes.values())
            self._stop_axes(axes)
            self._set_speeds({a: a.speed_deg_s for a in axes})
            self._set_accelerations({a: a.accel_deg_s2 for a in axes})
            states = self.read_state()
            # An axis still slowing down is not where it will stop: leave it unknown.
            self._commanded = {n: s.position_deg for n, s in states.items() if s.in_position}
            self._active = True

    def deactivate(self) -> None:
        """Stop all axes (hold) and refuse motion until activated again."""
        with self._lock:
            if self._open and self._active:
                self._stop_axes(list(self.model.axes.values()))
            self._active = False

    def close(self) -> None:
        """Stop, then disconnect. Safe to call twice, and after a failed open."""
        with self._lock:
            try:
                if self._open:
                    self._active = False
                    self._stop_moving()
            except HeadError as err:
                # Closing must finish even when the link is gone; say what was not done.
                log.warning("%s: could not stop the axes before closing: %s",
                            self.backend_name, err)
            finally:
                self._active = False
                if self._open:
                    self._open = False
                    self._close_device()

    def reconnect(self) -> ControllerInfo:
        """Close the link and open it again (after it was lost); motion must be
        activated again afterwards."""
        with self._lock:
            self._active = False
            if self._open:
                self._open = False
                self._close_device()
            info = self.open()
            # Whatever the axes did while the link was down, they hold now.
            self._stop_moving()
            return info

    def _stop_moving(self) -> None:
        """Stop the axes that move (and only those: a stop would re-enable a killed one).
        When the state cannot be read, every axis is stopped as far as the controller
        answers (an axis held where it is beats one left moving), and the read's error
        is raised."""
        try:
            states = self.read_state()
        except HeadError:
            try:
                self._stop_axes(list(self.model.axes.values()))
            except HeadError as err:
                log.warning("%s: stopping every axis after a failed read: %s",
                            self.backend_name, err)
            raise
        moving = [self.model.axes[n] for n, s in states.items()
                  if s.enabled and (s.velocity_deg_s != 0.0 or not s.in_position)]
        if moving:
            self._stop_axes(moving)
        for a in moving:
            self._commanded.pop(a.name, None)

    def __enter__(self) -> MotionController:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- reading -----------------------------------------------------------------------
    def read_state(self) -> dict[str, AxisState]:
        """All axes in one transaction. Notices a controller that lost its homing. A state
        that cannot be true raises :class:`ImplausibleStateError` and is not kept."""
        with self._lock:
            self._require_open()
            began = self.clock.monotonic()
            return self._take(self._read_states(), began)

    def read_axes(self, names: Iterable[str]) -> dict[str, AxisState]:
        """Only the axes ``names``, in one transaction (less on the line than
        :meth:`read_state`), checked as it checks them; :attr:`last_state` keeps the
        others as they were last read."""
        with self._lock:
            self._require_open()
            specs = self._specs(names)
            began = self.clock.monotonic()
            return self._take(self._read_axis_states(specs), began)

    def _take(self, states: dict[str, AxisState], began: float) -> dict[str, AxisState]:
        now = self.clock.monotonic()
        for name, state in states.items():
            since = self._read_began.get(name)
            check_plausible(self.model, {name: state}, self._last_state,
                            None if since is None else now - since, self.position_margin_deg)
        # A homing that completed (even one whose wait was cancelled or timed out) is
        # over: a later loss of the flag is a reset again.
        self._homing -= {n for n, s in states.items() if s.homed}
        lost = [n for n, s in states.items() if not s.homed and n not in self._homing
                and self._last_state.get(n, s).homed]
        if lost:
            # A homed axis does not forget on its own: the controller was reset.
            self.resets_detected += 1
        self._last_state = {**self._last_state, **states}
        self._read_began.update(dict.fromkeys(states, began))
        self.last_read_s = self.clock.monotonic()
        return states

    def verify(self) -> None:
        """Check that the controller answers, and answers for this request: what a
        controller that lags an exchange behind or refuses everything cannot pass. Raises
        the driver's error if not. Cheap: the daemon calls it about once a second while
        idle, and to decide that a link it recovers is good again."""
        with self._lock:
            self._require_open()
            self._verify()

    def _verify(self) -> None:
        """The backend's check of the link; by default, a state read."""
        self.read_state()

    @property
    def last_state(self) -> dict[str, AxisState]:
        return dict(self._last_state)

    @property
    def commanded(self) -> dict[str, float]:
        """Where each axis was last sent, in degrees, for the axes whose target is known:
        an axis that was stopped, killed or told to home has none until it is read in
        position again (activated, homed)."""
        return dict(self._commanded)        # one C-level copy: no thread sees it half-made

    @property
    def needs_homing(self) -> list[str]:
        return [n for n, s in self._last_state.items() if not s.homed]

    # ---- motion ------------------------------------------------------------------------
    def move(self, targets: Mapping[str, float]) -> None:
        """Absolute move of several axes at once. Every target is checked against its
        soft limit before anything is sent; one bad target refuses the whole move."""
        with self._lock:
            checked = self._check_targets(targets)
            self._move_absolute(checked)
            for axis, deg in checked.items():
                self._commanded[axis.name] = deg

    def move_relative(self, deltas: Mapping[str, float]) -> None:
        """Move by ``deltas`` from the commanded positions. Sent as absolute targets, each
        checked against its soft limit: the controller's own idea of the commanded
        position (after a stop, a lost reply) can never carry an axis past a limit.
        Where the commanded position is not known (after stop, kill, home), the axes
        are read first."""
        with self._lock:
            self._require_active()
            for name in deltas:
                self._spec(name)
            if any(n not in self._commanded for n in deltas):
                fresh = self.read_state()
                for n in deltas:
                    self._commanded.setdefault(n, fresh[n].position_deg)
            targets = {n: self._commanded[n] + _finite(n, d) for n, d in deltas.items()}
            self.move(targets)

    def set_speed(self, speeds: Mapping[str, float]) -> None:
        """Jog speeds in deg/s, each in (0, the axis's configured speed]."""
        with self._lock:
            self._require_open()
            self._set_speeds(self._check_rates(speeds, "speed_deg_s"))

    def set_acceleration(self, accels: Mapping[str, float]) -> None:
        """Jog accelerations in deg/s², each in (0, the axis's configured acceleration]."""
        with self._lock:
            self._require_open()
            self._set_accelerations(self._check_rates(accels, "accel_deg_s2"))

    def home(self, axes: Iterable[str] | None = None) -> None:
        """Start homing; see :meth:`wait_homed`."""
        with self._lock:
            self._require_active()
            specs = self._specs(axes)
            self._homing.update(a.name for a in specs)
            self._home_axes(specs)
            for a in specs:
                self._commanded.pop(a.name, None)

    def stop(self, axes: Iterable[str] | None = None) -> None:
        """Decelerate and hold. Allowed whenever open."""
        with self._lock:
            self._require_open()
            specs = self._specs(axes)
            self._stop_axes(specs)
            for a in specs:
                self._commanded.pop(a.name, None)

    def kill(self, axes: Iterable[str] | None = None) -> None:
        """Amplifiers off at once. Allowed whenever open."""
        with self._lock:
            self._require_open()
            specs = self._specs(axes)
            self._kill_axes(specs)
            for a in specs:
                self._commanded.pop(a.name, None)

    # ---- waiting -----------------------------------------------------------------------
    def wait_homed(self, axes: Iterable[str] | None = None, timeout_s: float = 60.0,
                   poll_s: float = 0.02,
                   check: Callable[[], None] | None = None) -> dict[str, AxisState]:
        """Until the axes are homed and in position. ``check`` is called on every poll
        and may raise to give up (a caller's cancel)."""
        names = [a.name for a in self._specs(axes)]
        states = self._wait(lambda st: all(st[n].homed and st[n].in_position for n in names),
                            names, timeout_s, poll_s, "homing", check)
        for n in names:
            self._commanded[n] = states[n].position_deg
            self._homing.discard(n)
        return states

    def wait_in_position(self, axes: Iterable[str] | None = None, timeout_s: float = 10.0,
                         poll_s: float = 0.005,
                         check: Callable[[], None] | None = None) -> dict[str, AxisState]:
        """Until the axes are in position (see :meth:`wait_homed` for ``check``)."""
        names = [a.name for a in self._specs(axes)]
        return self._wait(lambda st: all(st[n].in_position for n in names),
                          names, timeout_s, poll_s, "move", check)

    def _wait(self, done: Any, names: list[str], timeout_s: float, poll_s: float,
              what: str, check: Callable[[], None] | None = None) -> dict[str, AxisState]:
        deadline = self.clock.monotonic() + timeout_s
        while True:
            if check is not None:
                check()
            states = self.read_state()
            faults = [n for n in names if states[n].fault or not states[n].enabled
                      or states[n].limit is not None]
            if faults:
                n = faults[0]
                raise FaultError(f"{what} of {n} failed: "
                                 f"{states[n].fault_reason or 'amplifier off'}", axis=n)
            if done(states):
                return states
            if self.clock.monotonic() >= deadline:
                pending = ", ".join(names)
                raise HeadTimeoutError(f"{what} of {pending} not finished after {timeout_s:g} s")
            self.clock.sleep(poll_s)

    # ---- checks ------------------------------------------------------------------------
    def _require_open(self) -> None:
        if not self._open:
            raise NotConfiguredError(f"{self.backend_name} controller is not open")

    def _require_active(self) -> None:
        self._require_open()
        if not self._active:
            raise NotConfiguredError(f"{self.backend_name} controller is not activated; "
                                     "call activate() before moving")

    def _spec(self, name: str) -> AxisSpec:
        if name not in self.model.axes:
            raise NotConfiguredError(f"{unknown_axis(name, self.model)}", axis=str(name))
        return self.model.axes[name]

    def _specs(self, names: Iterable[str] | None) -> list[AxisSpec]:
        if names is None:
            return list(self.model.axes.values())
        return [self._spec(n) for n in names]

    def _check_targets(self, targets: Mapping[str, float]) -> dict[AxisSpec, float]:
        self._require_active()
        checked: dict[AxisSpec, float] = {}
        for name, deg in targets.items():
            axis = self._spec(name)
            deg = _finite(name, deg)
            if not axis.within_limits(deg):
                raise LimitError(f"{name} target {deg:.4f} deg is outside the soft limits "
                                 f"[{axis.min_deg:g}, {axis.max_deg:g}]", axis=name)
            state = self._last_state.get(name)
            if state is not None and not state.homed:
                raise NotConfiguredError(f"{name} is not homed; home it before moving "
                                         "(was the controller reset?)", axis=name)
            checked[axis] = deg
        return checked

    def _check_rates(self, rates: Mapping[str, float], key: str) -> dict[AxisSpec, float]:
        checked: dict[AxisSpec, float] = {}
        for name, value in rates.items():
            axis = self._spec(name)
            value = _finite(name, value)
            top = getattr(axis, key)
            if not 0 < value <= top:
                raise LimitError(f"{name} {key} {value:g} is outside (0, {top:g}]", axis=name)
            checked[axis] = value
        return checked


def check_plausible(model: HeadModel, states: Mapping[str, AxisState],
                    last: Mapping[str, AxisState], seconds: float | None,
                    margin_deg: float) -> None:
    """Raise :class:`ImplausibleStateError` unless every position lies within its axis's
    travel and no further from the ``last`` good read (``seconds`` before, from the start
    of that read) than the axis can move in between: else the controller (or the line)
    is wrong, whatever the rest of the read says."""
    for name, state in states.items():
        axis = model.axes[name]
        deg = state.position_deg
        if state.homed:
            lo, hi = axis.min_deg - margin_deg, axis.max_deg + margin_deg
            why = (f"more than motion.position_margin_deg = {margin_deg:g} deg beyond its "
                   f"soft limits [{axis.min_deg:g}, {axis.max_deg:g}]")
        else:
            # Counted from where it powered up, which may be anywhere in its travel.
            travel = axis.max_deg - axis.min_deg
            lo, hi = -travel - 2 * margin_deg, travel + 2 * margin_deg
            why = (f"not homed, so counted from where it powered up: more than its "
                   f"{travel:g} deg travel and twice motion.position_margin_deg")
        if not (math.isfinite(deg) and lo <= deg <= hi):
            raise ImplausibleStateError(f"{name} reads {deg:.3f} deg, {why}", axis=name)
        before = last.get(name)
        # Only within one frame: homing moves the reported zero, and so does a reset of an
        # axis not yet homed (which no flag shows).
        if before is None or seconds is None or not (before.homed and state.homed):
            continue
        reach = _SPEED_TOLERANCE * axis.speed_deg_s * seconds + margin_deg
        jump = abs(deg - before.position_deg)
        if jump > reach:
            raise ImplausibleStateError(
                f"{name} reads {deg:.3f} deg, {jump:.3f} deg from {before.position_deg:.3f} "
                f"deg read {seconds:.3f} s before: faster than its {axis.speed_deg_s:g} "
                f"deg/s (with motion.position_margin_deg = {margin_deg:g} deg)", axis=name)


def _finite(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise LimitError(f"{name}: {value!r} is not a number", axis=name)
    value = float(value)
    if not math.isfinite(value):
        raise LimitError(f"{name}: {value} is not a finite number", axis=name)
    return value


@dataclass(frozen=True)
class StereoFrame:
    """A left/right pair with both capture times (monotonic seconds). A head with one
    camera (a UniSight's: the right one) has ``left`` None and ``t_left`` its time."""

    left: np.ndarray | None
    right: np.ndarray
    t_left: float
    t_right: float
    sequence: int

    @property
    def skew_s(self) -> float:
        return self.t_right - self.t_left

    def images(self) -> dict[str, tuple[np.ndarray, float]]:
        """Each image there is, with its capture time, by side."""
        both = {"left": (self.left, self.t_left), "right": (self.right, self.t_right)}
        return {side: (image, t) for side, (image, t) in both.items() if image is not None}


class StereoCamera(abc.ABC):
    """Two cameras grabbed as a pair (or, ``sides`` ("right",), a head's one camera). A
    grab waits for the next frame: cameras that run free pace whoever grabs them
    (``paced``); one that renders on demand does not."""

    backend_name: str = "abstract"
    paced: bool = True
    sides: tuple[str, ...] = SIDES

    @abc.abstractmethod
    def open(self) -> None: ...

    @abc.abstractmethod
    def grab(self) -> StereoFrame: ...

    @abc.abstractmethod
    def close(self) -> None:
        """Release the devices; safe to call twice."""

    def __enter__(self) -> StereoCamera:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
