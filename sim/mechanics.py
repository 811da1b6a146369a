"""The one model of the simulated head's mechanics (docs/design.md, "The simulator").

Each axis works in encoder counts, as the controller does: trapezoidal motion
with speed and acceleration limits (the controller's jog I-variables), encoder
quantisation, limit switches a little beyond the soft limits, homing to a home
switch at joint angle 0, a following-error trip, and fault knobs (a stuck
axis, a drive alarm). Time comes from an injected clock; the state is advanced
to the clock's present in fixed 1 ms steps whenever it is looked at.

The PMAC server, the Modbus server and the in-process ``sim`` backend all
drive this same model.
"""

from __future__ import annotations

import bisect
import math
import random
import threading
from dataclasses import dataclass

from headd.drivers import pmac
from headd.drivers.clock import Clock
from headd.drivers.model import AXIS_NAMES, AxisSpec, HeadModel
from headd.sim.unit import draw_unit

STEP_S = 0.001
HISTORY_S = 1.0                # how far back the true joint angles are kept (the cameras'
                               # exposures lie at most a few frame periods back)


class SimCommandError(Exception):
    """A command the simulated controller refuses; ``error`` names the error (e.g.
    ``pmac.OPEN_LOOP``), which the dialect it speaks gives a code."""

    def __init__(self, error: str, motor: int) -> None:
        super().__init__(f"motor {motor}: {error.replace('_', ' ')}")
        self.error = error
        self.motor = motor


@dataclass
class AxisFaults:
    stuck: bool = False          # the axis stops following its commanded trajectory
    alarm: int = 0               # a drive alarm code (Modbus drives); 0 = none


class SimAxis:
    """One simulated motor in counts. 'true' positions are relative to the home switch;
    the controller reports them relative to where it powered up until homed."""

    def __init__(self, spec: AxisSpec, *, power_on_deg: float = 0.0, hard_margin_deg: float = 2.0,
                 in_position_band_counts: float = 1.0, following_error_deg: float = 2.0,
                 settle_error_counts: float = 0.0, seed: int = 0) -> None:
        self.spec = spec
        # A servo holds its encoder, not its shaft: a move ends anywhere within
        # +-settle_error_counts of the target, and the encoder cannot tell where.
        self.settle_error = settle_error_counts
        self._rng = random.Random(seed)
        self._settled_at = 0.0
        cpd = spec.counts_per_deg
        # A reversed axis (negative counts per degree) has its switches the other way round.
        ends = sorted(((spec.min_deg - hard_margin_deg) * cpd,
                       (spec.max_deg + hard_margin_deg) * cpd))
        self.hard_min, self.hard_max = ends
        self.in_position_band = in_position_band_counts
        self.following_error_limit = abs(following_error_deg * cpd)
        self.default_speed = abs(spec.to_counts(spec.speed_deg_s)) / 1e3      # counts/ms
        self.default_accel = abs(spec.to_counts(spec.accel_deg_s2)) / 1e6     # counts/ms^2
        self.faults = AxisFaults()
        self.actual = power_on_deg * cpd
        self.power_up()

    def power_up(self) -> None:
        """State after power-on or a controller reset: loop closed, holding, not homed."""
        self.traj = self.actual
        self._settled_at = 0.0
        self.target = self.actual
        self.vel = 0.0
        self.offset = self.actual
        self.homed = False
        self.homing = False
        self.open_loop = False
        self.amp_enabled = True
        self.fatal_following_error = False
        self.jog_speed = self.default_speed
        self.jog_accel = self.default_accel

    # ---- what the controller reports ---------------------------------------------------
    @property
    def reported_counts(self) -> float:
        return float(round(self.actual - self.offset))

    @property
    def velocity_counts_ms(self) -> float:
        return 0.0 if self.faults.stuck else self.vel / 1e3

    @property
    def moving(self) -> bool:
        return self.vel != 0.0 or self.traj != self.target

    @property
    def negative_limit(self) -> bool:
        return self.actual <= self.hard_min

    @property
    def positive_limit(self) -> bool:
        return self.actual >= self.hard_max

    @property
    def in_position(self) -> bool:
        return (not self.open_loop and not self.homing and not self.moving
                and abs(self.actual - self.target) <= self.in_position_band)

    def status(self) -> pmac.MotorStatus:
        return pmac.MotorStatus(
            activated=True, negative_limit=self.negative_limit,
            positive_limit=self.positive_limit, amplifier_enabled=self.amp_enabled,
            open_loop=self.open_loop, home_complete=self.homed,
            fatal_following_error=self.fatal_following_error, in_position=self.in_position)

    # ---- commands (counts in the reported frame) ---------------------------------------
    def _require_closed_loop(self, motor: int) -> None:
        if self.open_loop:
            raise SimCommandError(pmac.OPEN_LOOP, motor)

    def jog_to(self, counts: float, motor: int) -> None:
        self._require_closed_loop(motor)
        self.homing = False
        self.target = self._clamp_into_travel(counts + self.offset)

    def jog_by(self, delta: float, motor: int) -> None:
        self._require_closed_loop(motor)
        self.homing = False
        self.target = self._clamp_into_travel(self.target + delta)

    def jog_stop(self) -> None:
        """Decelerate to a stop and hold; closes the loop of a killed motor."""
        if self.open_loop:
            self.open_loop = False
            self.amp_enabled = True
            self.fatal_following_error = False
            self.traj = self.target = self.actual
            self._settled_at = 0.0
            self.vel = 0.0
            return
        self.homing = False
        a = self.jog_accel * 1e6
        stopping = self.vel * abs(self.vel) / (2 * a) if a > 0 else 0.0
        self.target = self.traj + stopping

    def kill(self) -> None:
        self.open_loop = True
        self.amp_enabled = False
        self.homing = False
        self.vel = 0.0
        self.traj = self.target = self.actual
        self._settled_at = 0.0

    def home(self, motor: int) -> None:
        self._require_closed_loop(motor)
        if self.moving:
            raise SimCommandError(pmac.MOVE_NOT_FINISHED, motor)
        self.homing = True
        self.homed = False
        self.target = 0.0        # the home switch, in the true frame

    def _clamp_into_travel(self, true_counts: float) -> float:
        # The mechanics cannot go past its end stops; the limit switch trips first.
        span = 0.5 * (self.hard_max - self.hard_min)
        return min(max(true_counts, self.hard_min - span), self.hard_max + span)

    # ---- time ---------------------------------------------------------------------------
    def step(self, dt: float) -> None:
        if self.open_loop:
            return
        if self.moving:
            a = max(self.jog_accel * 1e6, 1e-9)
            vmax = max(self.jog_speed * 1e3, 1e-9)
            err = self.target - self.traj
            # The discrete time-optimal law: the fastest speed from which the axis can
            # still stop on the target decelerating by a*dt per step.
            adt = a * dt
            v_stop = adt * (math.sqrt(0.25 + 2.0 * abs(err) / (adt * dt)) - 0.5)
            v_des = math.copysign(min(vmax, v_stop), err)
            vel = self.vel + min(max(v_des - self.vel, -adt), adt)
            if abs(err) <= abs(vel) * dt + 1e-9 and abs(vel) <= adt + 1e-9:
                self.traj, self.vel = self.target, 0.0
                if self.settle_error > 0:
                    self._settled_at = self._rng.uniform(-self.settle_error, self.settle_error)
            else:
                self._settled_at = 0.0
                self.traj, self.vel = self.traj + vel * dt, vel
        if self.faults.stuck:
            if abs(self.traj - self.actual) > self.following_error_limit:
                self.kill()
                self.fatal_following_error = True
            return
        self.actual = self.traj + self._settled_at
        if self.actual <= self.hard_min or self.actual >= self.hard_max:
            # Limit switch: abort the move where it is.
            self.actual = min(max(self.actual, self.hard_min), self.hard_max)
            self.traj = self.target = self.actual
            self._settled_at = 0.0
            self.vel = 0.0
            self.homing = False
        if self.homing and not self.moving:
            self.homing = False
            self.homed = True
            self.offset = 0.0


class SimHead:
    """The four simulated axes, keyed by motor number, advanced on one clock.

    ``unit``: which physical unit (:mod:`headd.sim.unit`; 0 the ideal head). Its encoder
    zeros lie off the true zeros: the true angle the cameras see is the encoder's angle
    less the unit's zero offset (``true = read - offset``). The controller reports and
    commands encoder angles; the servers and the in-process backend all share this."""

    def __init__(self, model: HeadModel, clock: Clock, *,
                 power_on_deg: dict[str, float] | None = None,
                 settle_error_counts: float = 0.0, seed: int = 0, unit: int = 0) -> None:
        self.model = model
        self.clock = clock
        self.lock = threading.RLock()
        self.unit = draw_unit(unit, model)
        self.zero_offsets_deg = {name: self.unit.zero_offset(name) for name in AXIS_NAMES}
        power_on_deg = power_on_deg or {}
        self.axes: dict[int, SimAxis] = {
            spec.motor: SimAxis(spec, power_on_deg=power_on_deg.get(spec.name, 0.0),
                                settle_error_counts=settle_error_counts,
                                seed=seed * 16 + spec.motor)
            for spec in model.axes.values()}
        self.by_name: dict[str, SimAxis] = {a.spec.name: a for a in self.axes.values()}
        self._t = clock.monotonic()
        self.resets = 0
        # The true joint angles over the last HISTORY_S, every step while anything moves:
        # a camera's exposure lies in the past when its frame is delivered.
        self._names = tuple(self.by_name)
        self._ordered = [self.by_name[n] for n in self._names]
        self._history_t: list[float] = []
        self._history_q: list[tuple[float, ...]] = []     # each axis's actual counts
        self._record(self._t)

    def _record(self, t: float) -> None:
        self._history_t.append(t)
        self._history_q.append(tuple([a.actual for a in self._ordered]))
        if len(self._history_t) > 4096:
            keep = bisect.bisect_left(self._history_t, t - HISTORY_S)
            keep = min(keep, len(self._history_t) - 2)
            del self._history_t[:keep], self._history_q[:keep]

    def update(self) -> None:
        """Advance every axis to the clock's present."""
        with self.lock:
            now = self.clock.monotonic()
            if now <= self._t:
                return
            busy = [a for a in self.axes.values() if a.moving or a.homing or a.faults.stuck]
            if busy:
                steps = int(math.ceil((now - self._t) / STEP_S - 1e-9))
                dt = (now - self._t) / steps
                for i in range(steps):
                    for axis in busy:
                        axis.step(dt)
                    self._record(self._t + (i + 1) * dt)
            else:
                self._record(now)
            self._t = now

    def axis(self, motor: int) -> SimAxis:
        try:
            return self.axes[motor]
        except KeyError:
            raise SimCommandError(pmac.NOT_ACTIVATED, motor) from None

    def reset(self) -> None:
        """Controller reset: motion stops where it is, homing is lost."""
        with self.lock:
            self.update()
            for axis in self.axes.values():
                axis.power_up()
            self.resets += 1

    def true_angles(self, readings: dict[str, float]) -> dict[str, float]:
        """The true joint angles of all four joints when the encoders read ``readings``:
        an axis the head has not is held by its mount at the encoder's zero, which is off
        the true zero as a real mount is (``true = read - offset``)."""
        return {n: deg - self.zero_offsets_deg[n] for n, deg in self.model.joints(readings).items()}

    def joint_angles_deg(self) -> dict[str, float]:
        """The true joint angles (not the reported ones): what the cameras see."""
        with self.lock:
            self.update()
            return self.true_angles({name: a.actual / a.spec.counts_per_deg
                                     for name, a in self.by_name.items()})

    def joint_angles_at(self, t: float) -> dict[str, float]:
        """The true joint angles at clock time ``t`` (within the last HISTORY_S; before
        that, the oldest kept; after the present, the present)."""
        with self.lock:
            self.update()
            times, qs = self._history_t, self._history_q
            i = bisect.bisect_right(times, t)
            if i == 0:
                q = qs[0]
            elif i == len(times):
                q = qs[-1]
            else:
                t0, t1 = times[i - 1], times[i]
                w = 0.0 if t1 <= t0 else (t - t0) / (t1 - t0)
                q = tuple(a + w * (b - a) for a, b in zip(qs[i - 1], qs[i], strict=True))
            return self.true_angles({n: counts / a.spec.counts_per_deg for n, a, counts
                                     in zip(self._names, self._ordered, q, strict=True)})
