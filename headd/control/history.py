"""The joint angles as read, with the time of each read: what a frame's exposure time is
matched against (the image shows the head where it was when exposed, not when it was
delivered or when the axes were next read)."""

from __future__ import annotations

import bisect
from collections.abc import Mapping


class JointHistory:
    """Reads of some or all axes, each stamped with the middle of its transaction; the
    angle of an axis at any time between two of its reads is interpolated linearly,
    before the first it is the first, after the last the last."""

    def __init__(self, keep: int = 64) -> None:
        self.keep = keep
        self._times: dict[str, list[float]] = {}
        self._angles: dict[str, list[float]] = {}

    def add(self, t: float, angles: Mapping[str, float]) -> None:
        for name, deg in angles.items():
            times = self._times.setdefault(name, [])
            values = self._angles.setdefault(name, [])
            if times and t < times[-1]:
                continue                       # reads come in order; a late one adds nothing
            times.append(t)
            values.append(float(deg))
            if len(times) > self.keep:
                del times[0], values[0]

    def newest(self, name: str) -> float | None:
        """When ``name`` was last read, or None."""
        times = self._times.get(name)
        return times[-1] if times else None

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
