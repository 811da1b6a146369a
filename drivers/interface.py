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
import numbers
from collections.abc import Callable, Iterable, Mapping
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

from headd.drivers.clock import WALL_CLOCK, Clock
from headd.drivers.errors import (
    HeadError,
    LimitError,
    NotConfiguredError,
)
from headd.drivers.model import (
    DEFAULT_POSITION_MARGIN_DEG,
    MAX_MOVE_S,
    SIDES,
    AxisSpec,
    HeadModel,
    unknown_axis,
)
from headd.drivers.readings import AxisState, Readings, wait_for
from headd.drivers.turns import Turns

if TYPE_CHECKING:       # numpy's import is half a client's start-up: only a camera's images need it
    import numpy as np

log = logging.getLogger(__name__)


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
    # Whether each exchange waits on a serial line (the TRC's: 7 ms for one axis's state
    # at 38400 baud), time the calling thread has nothing to do in: a caller with work of
    # its own meanwhile (the vergence loop) runs its exchanges on a thread of their own.
    serial_line: bool = False

    def __init__(self, model: HeadModel, *, clock: Clock = WALL_CLOCK,
                 position_margin_deg: float = DEFAULT_POSITION_MARGIN_DEG) -> None:
        self.model = model
        self.clock = clock
        self.position_margin_deg = position_margin_deg
        self.info: ControllerInfo | None = None
        self._reads = Readings(model, clock, position_margin_deg)
        # One caller on the line at a time; a stop or a kill first (drivers/turns.py).
        self._lock = Turns()
        self._open = False
        self._active = False
        self._commanded: dict[str, float] = {}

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

    def _read_axis_positions(self, axes: list[AxisSpec]) -> dict[str, float]:
        """Only the positions of ``axes`` [deg], in one transaction; by default from their
        state. A backend whose line is slow asks for the positions alone."""
        return {n: s.position_deg for n, s in self._read_axis_states(axes).items()}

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
            return self._reads.take(self._read_states(), began)

    def read_axes(self, names: Iterable[str]) -> dict[str, AxisState]:
        """Only the axes ``names``, in one transaction (less on the line than
        :meth:`read_state`), checked as it checks them; :attr:`last_state` keeps the
        others as they were last read."""
        with self._lock:
            self._require_open()
            specs = axis_specs(self.model, names)
            began = self.clock.monotonic()
            return self._reads.take(self._read_axis_states(specs), began)

    def read_positions(self, names: Iterable[str]) -> dict[str, float]:
        """Only the positions of the axes ``names`` [deg], in one transaction (over a line,
        a third of the bytes of :meth:`read_axes`: no velocity, no status, so no fault,
        limit or lost homing is seen in it), each checked as :meth:`read_axes` checks its
        position, against the last full read; :attr:`last_state` is left as that read
        was (an axis not read yet is read in full)."""
        with self._lock:
            self._require_open()
            specs = axis_specs(self.model, names)
            began = self.clock.monotonic()
            if any(a.name not in self._reads.last for a in specs):
                states = self._reads.take(self._read_axis_states(specs), began)
                return {n: s.position_deg for n, s in states.items()}
            return self._reads.take_positions(self._read_axis_positions(specs))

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
        return dict(self._reads.last)

    @property
    def resets_detected(self) -> int:
        """How often a homed axis read unhomed outside a homing: the controller reset."""
        return self._reads.resets_detected

    @property
    def last_read_s(self) -> float | None:
        """The clock time of the last good state read."""
        return self._reads.last_read_s

    @property
    def commanded(self) -> dict[str, float]:
        """Where each axis was last sent, in degrees, for the axes whose target is known:
        an axis that was stopped, killed or told to home has none until it is read in
        position again (activated, homed)."""
        return dict(self._commanded)        # one C-level copy: no thread sees it half-made

    @property
    def needs_homing(self) -> list[str]:
        return [n for n, s in self._reads.last.items() if not s.homed]

    # ---- motion ------------------------------------------------------------------------
    def move(self, targets: Mapping[str, float], *,
             check: Callable[[], None] | None = None) -> None:
        """Absolute move of several axes at once. Every target is checked against its
        soft limit before anything is sent; one bad target refuses the whole move.
        ``check``, called with the line held just before the move is sent, may raise to
        not send it (a caller's cancel: a stop that came first is not undone by it)."""
        with self._lock:
            checked = self._checked_targets(targets)
            if check is not None:
                check()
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
                axis_spec(self.model, name)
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
            self._set_speeds(checked_rates(self.model, speeds, "speed_deg_s"))

    def set_acceleration(self, accels: Mapping[str, float]) -> None:
        """Jog accelerations in deg/s², each in (0, the axis's configured acceleration]."""
        with self._lock:
            self._require_open()
            self._set_accelerations(checked_rates(self.model, accels, "accel_deg_s2"))

    def home(self, axes: Iterable[str] | None = None) -> None:
        """Start homing; see :meth:`wait_homed`."""
        with self._lock:
            self._require_active()
            specs = axis_specs(self.model, axes)
            self._reads.homing.update(a.name for a in specs)
            self._home_axes(specs)
            for a in specs:
                self._commanded.pop(a.name, None)

    def stop(self, axes: Iterable[str] | None = None) -> None:
        """Decelerate and hold. Allowed whenever open; the line's next turn."""
        with self._lock.first():
            self._require_open()
            specs = axis_specs(self.model, axes)
            self._stop_axes(specs)
            for a in specs:
                self._commanded.pop(a.name, None)

    def kill(self, axes: Iterable[str] | None = None) -> None:
        """Amplifiers off at once. Allowed whenever open; the line's next turn."""
        with self._lock.first():
            self._require_open()
            specs = axis_specs(self.model, axes)
            self._kill_axes(specs)
            for a in specs:
                self._commanded.pop(a.name, None)

    # ---- waiting -----------------------------------------------------------------------
    def wait_homed(self, axes: Iterable[str] | None = None, timeout_s: float = 60.0,
                   poll_s: float = 0.02,
                   check: Callable[[], None] | None = None) -> dict[str, AxisState]:
        """Until the axes are homed and in position. ``check`` is called on every poll
        and may raise to give up (a caller's cancel)."""
        names = [a.name for a in axis_specs(self.model, axes)]
        states = wait_for(self.read_state, self.clock, names,
                          lambda st: all(st[n].homed and st[n].in_position for n in names),
                          timeout_s, poll_s, "homing", check)
        for n in names:
            self._commanded[n] = states[n].position_deg
            self._reads.homing.discard(n)
        return states

    def wait_in_position(self, axes: Iterable[str] | None = None, timeout_s: float = 10.0,
                         poll_s: float = 0.005,
                         check: Callable[[], None] | None = None) -> dict[str, AxisState]:
        """Until the axes are in position (see :meth:`wait_homed` for ``check``)."""
        names = [a.name for a in axis_specs(self.model, axes)]
        return wait_for(self.read_state, self.clock, names,
                        lambda st: all(st[n].in_position for n in names),
                        timeout_s, poll_s, "move", check)

    # ---- checks ------------------------------------------------------------------------
    def _require_open(self) -> None:
        if not self._open:
            raise NotConfiguredError(f"{self.backend_name} controller is not open")

    def _require_active(self) -> None:
        self._require_open()
        if not self._active:
            raise NotConfiguredError(f"{self.backend_name} controller is not activated; "
                                     "call activate() before moving")

    def _checked_targets(self, targets: Mapping[str, float]) -> dict[AxisSpec, float]:
        self._require_active()
        return checked_targets(self.model, targets, self._reads.last)


def axis_spec(model: HeadModel, name: str) -> AxisSpec:
    """The axis ``name`` of ``model``; a name that is none of its axes is refused in words."""
    if name not in model.axes:
        raise NotConfiguredError(f"{unknown_axis(name, model)}", axis=str(name))
    return model.axes[name]


def axis_specs(model: HeadModel, names: Iterable[str] | None) -> list[AxisSpec]:
    """The axes ``names`` (None: all) of ``model``."""
    if names is None:
        return list(model.axes.values())
    return [axis_spec(model, n) for n in names]


def check_soft_limit(axis: AxisSpec, deg: object) -> float:
    """``deg`` as a float, if it is a finite number within ``axis``'s soft limits (exactly
    at a limit is within); else :class:`LimitError`, in one message that names the axis,
    the value and the limits. The one soft-limit check: the driver's before it sends a
    move, and the daemon's, the loop's, the bus's and the calibration's before anything
    moves, so that a refusal reads the same whichever surface made it."""
    deg = _finite(axis.name, deg)
    if not axis.within_limits(deg):
        raise LimitError(f"{axis.name} {_shown_beyond(axis, deg)} deg is outside its soft "
                         f"limits [{axis.min_deg:g}, {axis.max_deg:g}] deg", axis=axis.name)
    return deg


def _shown_beyond(axis: AxisSpec, deg: float) -> str:
    """``deg`` (beyond ``axis``'s limits) in six figures, or as many more as it takes to
    read beyond them: a hair beyond a limit does not read as the limit itself (90.00001,
    not 90), and 1e308 is not written out in 309 digits."""
    for figures in range(6, 18):
        shown = f"{deg:.{figures}g}"
        if not axis.within_limits(float(shown)):
            return shown
    return repr(deg)


def clamped_to_soft_limits(axis: AxisSpec, deg: float) -> float:
    """``deg`` moved to the nearer soft limit of ``axis`` if it lies beyond one: for a
    caller that clamps rather than refuses, with the limits :func:`check_soft_limit`
    checks."""
    return min(max(deg, axis.min_deg), axis.max_deg)


def checked_targets(model: HeadModel, targets: Mapping[str, float],
                    last: Mapping[str, AxisState]) -> dict[AxisSpec, float]:
    """Each target a finite number inside its axis's soft limits, of an axis not read
    unhomed (``last``); one bad target refuses them all."""
    checked: dict[AxisSpec, float] = {}
    for name, deg in targets.items():
        axis = axis_spec(model, name)
        deg = check_soft_limit(axis, deg)
        state = last.get(name)
        if state is not None and not state.homed:
            raise NotConfiguredError(f"{name} is not homed; home it before moving "
                                     "(was the controller reset?)", axis=name)
        checked[axis] = deg
    return checked


def checked_rates(model: HeadModel, rates: Mapping[str, float],
                  key: str) -> dict[AxisSpec, float]:
    """Each rate (``key``: speed_deg_s or accel_deg_s2) in (0, the axis's configured]; a
    speed at least the axis's floor (:attr:`AxisSpec.min_speed_deg_s`: a move ends)."""
    checked: dict[AxisSpec, float] = {}
    for name, value in rates.items():
        axis = axis_spec(model, name)
        value = _finite(name, value)
        top = getattr(axis, key)
        if not 0 < value <= top:
            raise LimitError(f"{name} {key} {value:.4g} is outside (0, {top:g}]", axis=name)
        if key == "speed_deg_s" and value < axis.min_speed_deg_s:
            raise LimitError(f"{name} speed_deg_s {value:.4g} is below its floor "
                             f"{axis.min_speed_deg_s:.4g} (its soft range in "
                             f"{MAX_MOVE_S:g} s)", axis=name)
        checked[axis] = value
    return checked


def _finite(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):   # numpy's too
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


class WrappedStereoCamera(StereoCamera):
    """A camera that wraps another, ``raw``: the same backend, pacing and sides, opened
    and closed with it, and the rest of it (a simulator's truth and scene, a replay's
    timeline, a calibration) reached through the wrapper. Subclasses give ``grab``."""

    def __init__(self, raw: StereoCamera) -> None:
        self.raw = raw
        self.backend_name = raw.backend_name
        # Class attributes of StereoCamera, so __getattr__ would never forward them.
        self.paced = raw.paced
        self.sides = raw.sides

    def open(self) -> None:
        self.raw.open()

    def close(self) -> None:
        self.raw.close()

    def __getattr__(self, name: str) -> Any:
        if name == "raw":            # not set yet: no forwarding to itself
            raise AttributeError(name)
        return getattr(self.raw, name)
