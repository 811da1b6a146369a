"""The joint angles as read, with the time of each read, and the moves commanded between
them: what a frame's exposure time is matched against (the image shows the head where it
was when exposed, not when it was delivered or when the axes were next read)."""

from __future__ import annotations

import bisect
import math
from collections.abc import Mapping

from headd.drivers.model import AxisSpec


def move_seconds(axis: AxisSpec, distance_deg: float) -> float:
    """How long a jog of ``distance_deg`` takes at the axis's speed and acceleration (a
    trapezoid, or a triangle when it never reaches full speed)."""
    d, v, a = abs(distance_deg), axis.speed_deg_s, axis.accel_deg_s2
    return 2.0 * math.sqrt(d / a) if d < v * v / a else d / v + v / a


class JointHistory:
    """Reads of some or all axes, each stamped with the middle of its transaction, and
    the moves commanded (as where the axis starts and when it will have arrived); the
    angle of an axis between two samples is interpolated linearly, before the first it
    is the first, after the last the last. A move matters: reads are sparse (one a
    cycle), and an axis covers a small correction in a few ms just after it is sent, not
    evenly until the next read."""

    def __init__(self, keep: int = 64) -> None:
        self.keep = keep
        self._times: dict[str, list[float]] = {}
        self._angles: dict[str, list[float]] = {}
        self._read: dict[str, float] = {}          # each axis's newest read

    def add(self, t: float, angles: Mapping[str, float]) -> None:
        """A read at ``t``."""
        for name in angles:
            self._read[name] = max(t, self._read.get(name, t))
        self._insert(t, angles)

    def _insert(self, t: float, angles: Mapping[str, float]) -> None:
        for name, deg in angles.items():
            times = self._times.setdefault(name, [])
            values = self._angles.setdefault(name, [])
            # In time order: a read may come before a commanded move's predicted arrival.
            i = bisect.bisect_right(times, t)
            times.insert(i, t)
            values.insert(i, float(deg))
            if len(times) > self.keep:
                del times[0], values[0]

    def add_move(self, t: float, axis: AxisSpec, target_deg: float) -> None:
        """A move of ``axis`` to ``target_deg`` sent at ``t``: from where the history has
        it then, arriving after :func:`move_seconds`."""
        start = self.at(t).get(axis.name)
        if start is None:
            return
        self._insert(t, {axis.name: start})
        self._insert(t + move_seconds(axis, target_deg - start), {axis.name: target_deg})

    def newest(self, name: str) -> float | None:
        """When ``name`` was last read, or None."""
        return self._read.get(name)

    def covers(self, t: float, names: tuple[str, ...]) -> bool:
        """Whether each of the axes ``names`` has been read at or after ``t``."""
        return all((newest := self.newest(n)) is not None and newest >= t for n in names)

    def at(self, t: float) -> dict[str, float]:
        """Every axis's angle at time ``t``."""
        out = {}
        for name, times in self._times.items():
            values = self._angles[name]
            i = bisect.bisect_right(times, t)
            if i == 0:
                out[name] = values[0]
            elif i == len(times):
                out[name] = values[-1]
            else:
                t0, t1 = times[i - 1], times[i]
                w = (t - t0) / (t1 - t0) if t1 > t0 else 1.0
                out[name] = values[i - 1] + w * (values[i] - values[i - 1])
        return out
