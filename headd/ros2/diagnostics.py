"""The daemon's health as ``/diagnostics`` statuses (``diagnostic_msgs``, as
``diagnostic_aggregator`` and rqt_robot_monitor read them): the controller link, each
camera, and the mode with any fault, from what ``status`` reports (docs/messages.md),
once a second. Each status is named ``<namespace less its slash>: <part>``
(``headd/kiel: controller``), so that two heads on one graph keep theirs apart."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from headd.ros2.messages import Status

OK, WARN, ERROR = 0, 1, 2


@dataclass(frozen=True)
class Health:
    """What the daemon knows of itself at one time, as ``status`` shows it: ``mode``;
    ``fault`` and ``stalled`` (their JSON, or None); ``link_suspect`` (an error on the
    link not yet looked at); ``controller`` (the controller's info, None before it
    answers); ``recovery`` (the counts); ``cameras`` (the pairs' report, None without
    cameras) and their ``sides``."""

    t_mono: float
    mode: str
    fault: Mapping[str, Any] | None = None
    stalled: Mapping[str, Any] | None = None
    link_suspect: str | None = None
    controller: Mapping[str, Any] | None = None
    recovery: Mapping[str, Any] = field(default_factory=dict)
    cameras: Mapping[str, Any] | None = None
    sides: tuple[str, ...] = ()


def _text(value: Any) -> str:
    return "" if value is None else str(value)


@dataclass
class Diagnostics:
    """Statuses of successive :class:`Health` reports: a camera's rate is of the pairs
    since the report before."""

    name: str
    _last: Health | None = None

    def statuses(self, health: Health) -> list[Status]:
        last, self._last = self._last, health
        out = [self._controller(health), self._mode(health)]
        if health.cameras is not None:
            out += [self._camera(side, health, last) for side in health.sides]
        return out

    def _controller(self, h: Health) -> Status:
        info = dict(h.controller or {})
        values = {key: _text(info.get(key)) for key in ("backend", "model", "version", "port")}
        values.update({key: _text(v) for key, v in h.recovery.items()})
        hardware = " ".join(_text(info.get(k)) for k in ("backend", "port") if info.get(k))
        if h.fault is not None:
            level, message = ERROR, f"fault: {h.fault.get('reason')}"
        elif h.controller is None:
            level, message = WARN, "not open yet"
        elif h.link_suspect is not None:
            level, message = WARN, f"an exchange failed: {h.link_suspect}"
        else:
            level, message = OK, "link up"
        return level, f"{self.name}: controller", message, hardware, values

    def _mode(self, h: Health) -> Status:
        values = {"mode": h.mode}
        trouble = h.fault or h.stalled
        if trouble is None:
            return OK, f"{self.name}: mode", h.mode, "", values
        values.update({key: _text(v) for key, v in trouble.items()})
        what = "fault" if h.fault is not None else "stalled"
        return ERROR, f"{self.name}: mode", f"{h.mode}: {what}: {trouble.get('reason')}", "", values

    def _camera(self, side: str, h: Health, last: Health | None) -> Status:
        cams = dict(h.cameras or {})
        before = dict(last.cameras or {}) if last is not None else {}
        dt = h.t_mono - last.t_mono if last is not None else 0.0
        pairs, dropped = cams.get("pairs", 0), cams.get("dropped", 0)
        rate = (pairs - before.get("pairs", pairs)) / dt if dt > 0 else 0.0
        new_drops = dropped - before.get("dropped", dropped)
        values = {"rate_hz": f"{rate:.2f}", "pairs": _text(pairs), "dropped": _text(dropped),
                  "skew_s": _text(cams.get("skew_s")), "max_skew_s": _text(cams.get("max_skew_s"))}
        if new_drops > 0:
            level, message = WARN, (f"{new_drops} pairs dropped since the last report (their "
                                    f"images over {cams.get('max_skew_s')} s apart)")
        else:
            level, message = OK, f"pairs at {rate:.1f} Hz"
        return level, f"{self.name}: {side} camera", message, _text(cams.get("backend")), values
