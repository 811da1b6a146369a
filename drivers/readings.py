"""What a motion controller has read of its axes: each axis's state (:class:`AxisState`),
the last good read of each and when it was sent, whether a read can be true
(:func:`check_plausible`), whether the controller lost its homing; and the wait until the
reads say the axes are done (:func:`wait_for`). The controller
(:mod:`headd.drivers.interface`) composes a :class:`Readings`; nothing here knows it."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import Any

from headd.drivers.clock import Clock
from headd.drivers.errors import FaultError, HeadTimeoutError, ImplausibleStateError
from headd.drivers.model import HeadModel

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


class Readings:
    """The reads a controller kept: ``last`` (each axis's last good state), ``began``
    (when the transaction of each was sent), ``homing`` (the axes told to home, whose lost
    flag is no reset), ``resets_detected`` and ``last_read_s`` (the clock time of the
    last good read)."""

    def __init__(self, model: HeadModel, clock: Clock, margin_deg: float) -> None:
        self.model = model
        self.clock = clock
        self.margin_deg = margin_deg
        self.last: dict[str, AxisState] = {}
        self.began: dict[str, float] = {}
        self.homing: set[str] = set()
        self.resets_detected = 0
        self.last_read_s: float | None = None

    def take(self, states: dict[str, AxisState], began: float) -> dict[str, AxisState]:
        """Keep ``states`` (read in a transaction sent at ``began``) if each can be true
        (:func:`check_plausible`; else raised, and nothing kept); count a reset."""
        now = self.clock.monotonic()
        for name, state in states.items():
            since = self.began.get(name)
            check_plausible(self.model, {name: state}, self.last,
                            None if since is None else now - since, self.margin_deg)
        # A homing that completed (even one whose wait was cancelled or timed out) is
        # over: a later loss of the flag is a reset again.
        self.homing -= {n for n, s in states.items() if s.homed}
        lost = [n for n, s in states.items() if not s.homed and n not in self.homing
                and self.last.get(n, s).homed]
        if lost:
            # A homed axis does not forget on its own: the controller was reset.
            self.resets_detected += 1
        self.last = {**self.last, **states}
        self.began.update(dict.fromkeys(states, began))
        self.last_read_s = self.clock.monotonic()
        return states


    def take_positions(self, positions: dict[str, float]) -> dict[str, float]:
        """Check ``positions`` (read alone, of axes read in full before) as :meth:`take`
        checks a state's, with the flags of the last full read; raised if one cannot be
        true. Not kept in ``last``: that stays each axis's last full state."""
        now = self.clock.monotonic()
        for name, deg in positions.items():
            before = self.last[name]
            since = self.began.get(name)
            check_plausible(self.model, {name: replace(before, position_deg=deg)}, self.last,
                            None if since is None else now - since, self.margin_deg)
        self.last_read_s = self.clock.monotonic()
        return positions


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


def wait_for(read: Callable[[], dict[str, AxisState]], clock: Clock, names: list[str],
             done: Callable[[dict[str, AxisState]], bool], timeout_s: float, poll_s: float,
             what: str, check: Callable[[], None] | None = None) -> dict[str, AxisState]:
    """``read`` every ``poll_s`` until ``done`` says the axes ``names`` are; a fault of one
    (following error, amplifier off, limit switch) is a :class:`FaultError` naming ``what``,
    no end within ``timeout_s`` a :class:`HeadTimeoutError`; ``check`` is called on every
    poll and may raise to give up (a caller's cancel)."""
    deadline = clock.monotonic() + timeout_s
    while True:
        if check is not None:
            check()
        states = read()
        faults = [n for n in names if states[n].fault or not states[n].enabled
                  or states[n].limit is not None]
        if faults:
            n = faults[0]
            raise FaultError(f"{what} of {n} failed: "
                             f"{states[n].fault_reason or 'amplifier off'}", axis=n)
        if done(states):
            return states
        if clock.monotonic() >= deadline:
            pending = ", ".join(names)
            raise HeadTimeoutError(f"{what} of {pending} not finished after {timeout_s:g} s")
        clock.sleep(poll_s)
