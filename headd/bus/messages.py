"""Every message headd sends or takes over the bus, in one place (see docs/messages.md).

Payloads are JSON objects with a ``schema`` field (name and version) and timestamps:
``t`` in seconds since the epoch (for people and other machines) and ``t_mono``, the
sender's monotonic clock (for intervals on one machine). Commands are validated here
before anything moves; a bad one raises :class:`CommandError` with what was wrong.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from headd.drivers.errors import LimitError
from headd.drivers.interface import AxisState, check_soft_limit
from headd.drivers.model import AXIS_NAMES, FIXED_DEG, MAX_MOVE_S, HeadModel, unknown_axis

SCHEMA_STATE = "headd/state/1"
SCHEMA_VERGENCE = "headd/vergence/1"
SCHEMA_DEPTH_POINT = "headd/depth-point/1"
SCHEMA_DEPTH_MAP = "headd/depth-map/1"
SCHEMA_CAMERA_IMAGE = "headd/camera-image/1"
SCHEMA_REPLY = "headd/reply/1"
SCHEMA_ERROR = "headd/error/1"
SCHEMA_SENDER = "headd/sender/1"

COMMANDS = ("fixate", "explore", "move", "stop", "home", "status", "map")
# The cameras at their frame rate, under a verbatim chunk: no ``headd/<head>/**`` (headd
# watch, headd record) matches it, so only a subscriber that asks for them by name (headd
# web, for a page that wants images) makes the daemon encode them.
LIVE = "@live"

# A command is a few dozen bytes of JSON, two levels deep: a payload beyond these limits
# is refused before it is parsed, and a bad value is named in at most ECHO_CHARS.
MAX_PAYLOAD_BYTES = 4096
MAX_DEPTH = 8
ECHO_CHARS = 80


class CommandError(ValueError):
    """A command refused before anything moved; the message says why."""


def stamp(schema: str, body: dict[str, Any]) -> dict[str, Any]:
    return {"schema": schema, "t": round(time.time(), 6), "t_mono": round(time.monotonic(), 6),
            **body}


def encode(message: dict[str, Any]) -> bytes:
    return json.dumps(message, allow_nan=False, separators=(",", ":")).encode()


def state_message(head: str, states: dict[str, AxisState], mode: str,
                  fault: dict[str, Any] | None = None,
                  skew_s: float | None = None) -> dict[str, Any]:
    """``fault`` says what is wrong while the daemon recovers (null otherwise); the axes
    are then the last ones read. ``skew_s`` is the last camera pair's (null before one,
    or without cameras)."""
    return stamp(SCHEMA_STATE, {"head": head, "mode": mode, "fault": fault,
                                "axes": {n: s.to_json() for n, s in states.items()},
                                "skew_s": skew_s})


def vergence_message(head: str, level: int, dc_px: float | None, delta_deg: float,
                     converged: bool, joints_deg: dict[str, float] | None = None,
                     exposure_t: float | None = None) -> dict[str, Any]:
    """One cycle; ``joints_deg`` the encoder readings at its frame's exposure (wall clock
    ``exposure_t``), as the loop interpolated them."""
    return stamp(SCHEMA_VERGENCE, {
        "head": head, "level": level, "dc_px": dc_px, "command_deg": delta_deg,
        "converged": converged,
        "joints_deg": None if joints_deg is None else {k: round(v, 6)
                                                       for k, v in joints_deg.items()},
        "exposure_t": None if exposure_t is None else round(exposure_t, 6)})


def camera_image_metadata(head: str, side: str, exposure_t: float, sequence: int,
                          width: int, height: int, joints_deg: dict[str, float],
                          joints_from: str) -> dict[str, Any]:
    """What goes with one camera's JPEG (in the sample's attachment): its exposure
    (``stamp``, wall clock), the pair's ``sequence``, its size, and the encoder readings
    at that exposure: as the vergence loop interpolated them (``joints_from`` "loop"), or,
    for a frame grabbed while the loop was idle, the latest state read ("state")."""
    return stamp(SCHEMA_CAMERA_IMAGE, {
        "head": head, "side": side, "stamp": round(exposure_t, 6), "sequence": sequence,
        "width": width, "height": height, "encoding": "image/jpeg",
        "joints_deg": {k: round(v, 6) for k, v in joints_deg.items()},
        "joints_from": joints_from})


def depth_point_message(head: str, point: Any, sigma_mm: float | None,
                        job: int | None = None) -> dict[str, Any]:
    """A converged fixation. ``cues`` carries each depth cue's estimate and sigma (a cue
    without one gives its reason), ``fused`` the combined estimate."""
    z = round(point.z_mm, 2)
    sigma = None if sigma_mm is None else round(sigma_mm, 3)
    cues = getattr(point, "cues", None) or {"vergence": {"z_mm": z, "sigma_mm": sigma}}
    fused = getattr(point, "fused", None) or {"z_mm": z, "sigma_mm": sigma}
    return stamp(SCHEMA_DEPTH_POINT, {
        "head": head, "job": job,
        "azimuth_deg": round(point.azimuth_deg, 4), "elevation_deg": round(point.elevation_deg, 4),
        "z_mm": z,
        "cues": cues, "fused": fused,
        "cycles": point.cycles, "seconds": round(point.seconds, 4),
        "residual_px": round(point.residual_px, 4),
        "joints_deg": {k: round(v, 4) for k, v in point.joints.items()},
        "z_true_mm": None if point.z_true_mm is None else round(point.z_true_mm, 2),
    })


def depth_map_message(head: str, depth_map: Any, job: int | None, status: str,
                      views_done: int, views: int) -> dict[str, Any]:
    return stamp(SCHEMA_DEPTH_MAP, {"head": head, "job": job, "status": status,
                                    "views_done": views_done, "views": views,
                                    **depth_map.to_json()})


def reply_message(command: str, body: dict[str, Any]) -> dict[str, Any]:
    return stamp(SCHEMA_REPLY, {"command": command, "ok": True, **body})


def error_message(command: str, error: str) -> dict[str, Any]:
    return stamp(SCHEMA_ERROR, {"command": command, "ok": False, "error": error})


def sender_attachment(user: str, session: str) -> bytes:
    """What a client attaches to its command queries: who sends them (``headd/sender/1``).
    Zenoh tells a queryable nothing of the session that asked; this is the client's own
    word, for the journal, and grants nothing (Zenoh's access control does that)."""
    return encode({"schema": SCHEMA_SENDER, "user": user, "session": session})


def sender_of(attachment: bytes | None) -> str:
    """Who sent a command, from its query's attachment, as the journal says it:
    ``user 'alice' (session 1a2b3c4d)``, ``session 1a2b3c4d`` without a login, or
    ``anonymous`` (no attachment: a raw Zenoh query)."""
    try:
        sender = json.loads(attachment) if attachment else None
    except ValueError:
        sender = None
    if not isinstance(sender, dict) or sender.get("schema") != SCHEMA_SENDER:
        return "anonymous"
    user, session = sender.get("user"), sender.get("session")
    session = f"session {session[:8]}" if isinstance(session, str) and session else ""
    if isinstance(user, str) and user:
        return f"user {shorten(user, 32)!r}" + (f" ({session})" if session else "")
    return session or "anonymous"


# ---- commands ----------------------------------------------------------------------------
def shorten(text: str, limit: int = ECHO_CHARS) -> str:
    """``text`` cut to ``limit`` characters with an ellipsis: an error names bad input, it
    does not send it back whole."""
    return text if len(text) <= limit else text[:limit - 1] + "\u2026"


def show(value: Any) -> str:
    """A value of a payload as JSON, shortened."""
    try:
        text = json.dumps(value)
    except (ValueError, TypeError, RecursionError):     # an integer too long to print
        text = type(value).__name__
    return shorten(text)


def check_size(command: str, size: int) -> None:
    """Refuse a payload over MAX_PAYLOAD_BYTES, before it is copied or parsed."""
    if size > MAX_PAYLOAD_BYTES:
        raise CommandError(f"{command}: the payload is {size} bytes; at most "
                           f"{MAX_PAYLOAD_BYTES} are accepted")


def parse_payload(command: str, raw: bytes | None) -> dict[str, Any]:
    """The command's JSON object; an empty payload is ``{}``."""
    if raw is None or not raw.strip():
        return {}
    check_size(command, len(raw))
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise CommandError(f"{command}: the payload is not UTF-8 text") from None
    too_deep = CommandError(f"{command}: the payload nests deeper than {MAX_DEPTH} levels")
    try:
        value = json.loads(text, parse_constant=_refuse_constant)
    except CommandError:
        raise
    except RecursionError:
        raise too_deep from None
    except ValueError as err:
        raise CommandError(f"{command}: the payload is not JSON ({shorten(str(err))})") from None
    if not isinstance(value, dict):
        raise CommandError(f"{command}: the payload must be a JSON object, not "
                           f"{type(value).__name__}")
    if _depth(value) > MAX_DEPTH:
        raise too_deep
    return value


def _depth(value: Any) -> int:
    """How deep lists and objects nest in ``value`` (without recursion; it stops counting
    past MAX_DEPTH)."""
    deepest, stack = 0, [(value, 1)]
    while stack and deepest <= MAX_DEPTH:
        item, depth = stack.pop()
        if isinstance(item, (dict, list)):
            deepest = max(deepest, depth)
            stack.extend((v, depth + 1) for v in (item.values() if isinstance(item, dict)
                                                  else item))
    return deepest


def _refuse_constant(name: str) -> None:
    raise CommandError(f"{name} is not a number headd accepts")


def _fields(command: str, payload: dict[str, Any], required: tuple[str, ...],
            optional: tuple[str, ...] = ()) -> None:
    unknown = sorted(set(payload) - set(required) - set(optional))
    if unknown:
        allowed = ", ".join(required + optional) or "none"
        raise CommandError(f"{command}: unknown field {shorten(repr(unknown[0]))}; "
                           f"allowed: {allowed}")
    missing = [k for k in required if k not in payload]
    if missing:
        raise CommandError(f"{command}: missing field {missing[0]!r}")


def _number(command: str, field: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise CommandError(f"{command}: {field} must be a number, not {show(value)}")
    try:
        number = float(value)
    except OverflowError:          # an integer of hundreds of digits
        raise CommandError(f"{command}: {field} must be finite, not {show(value)} (too large "
                           "for a number of degrees)") from None
    if not math.isfinite(number):
        raise CommandError(f"{command}: {field} must be finite, not {value}")
    return number


def _range(command: str, field: str, value: Any) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise CommandError(f"{command}: {field} must be [low, high] in degrees, not "
                           f"{show(value)}")
    lo, hi = (_number(command, f"{field}[{i}]", v) for i, v in enumerate(value))
    if lo > hi:
        raise CommandError(f"{command}: {field} [{lo:g}, {hi:g}] is not in order")
    return lo, hi


def _travel(model: HeadModel, name: str) -> tuple[float, float]:
    """An axis's soft limits; one the head has not, its fixed angle."""
    spec = model.axes.get(name)
    return (spec.min_deg, spec.max_deg) if spec else (FIXED_DEG, FIXED_DEG)


def reachable(model: HeadModel, azimuth_deg: float, elevation_deg: float) -> str | None:
    """Why the head cannot look in this direction within its soft limits, or None. A
    head without pan turns only its right camera; one without tilt looks level."""
    pan = _travel(model, "pan")
    low, high = _travel(model, "right_vergence")
    verg = min(high, -low)              # inward and outward alike
    lo, hi = pan[0] - verg, pan[1] + verg
    if not lo <= azimuth_deg <= hi:
        by = (f"pan soft limits [{pan[0]:g}, {pan[1]:g}]" if "pan" in model.axes
              else f"no pan on this {model.shape} head: the right vergence's reach")
        return (f"azimuth {azimuth_deg:g} deg is outside what the head can reach "
                f"[{lo:g}, {hi:g}] ({by})")
    if "tilt" not in model.axes and elevation_deg != FIXED_DEG:
        return (f"elevation {elevation_deg:g} deg needs the tilt axis, which this "
                f"{model.shape} head has not: it looks level (elevation {FIXED_DEG:g})")
    if "tilt" in model.axes:
        try:
            check_soft_limit(model.axes["tilt"], elevation_deg)
        except LimitError as err:
            return f"elevation: {err}"
    return None


def require_axes(command: str, model: HeadModel, names: tuple[str, ...], why: str) -> None:
    """Refuse ``command`` naming the axes of ``names`` this head has not."""
    missing = model.missing(*names)
    if missing:
        raise CommandError(f"{command}: this {model.shape} head has no {', '.join(missing)} "
                           f"(head.shape; its axes: {', '.join(model.axes)}); {why}")


def validate_fixate(payload: dict[str, Any], model: HeadModel) -> tuple[float, float]:
    _fields("fixate", payload, ("azimuth_deg", "elevation_deg"))
    az = _number("fixate", "azimuth_deg", payload["azimuth_deg"])
    el = _number("fixate", "elevation_deg", payload["elevation_deg"])
    why = reachable(model, az, el)
    if why:
        raise CommandError(f"fixate: {why}")
    return az, el


def validate_explore(payload: dict[str, Any], model: HeadModel,
                     default: tuple[tuple[float, float], tuple[float, float]]
                     ) -> tuple[tuple[float, float], tuple[float, float]]:
    _fields("explore", payload, (), ("azimuth", "elevation"))
    az = _range("explore", "azimuth", payload["azimuth"]) if "azimuth" in payload else default[0]
    el = (_range("explore", "elevation", payload["elevation"]) if "elevation" in payload
          else default[1])
    require_axes("explore", model, AXIS_NAMES, "an exploration turns the head to views "
                 "and verges on each point")
    # The exploration turns the head to views across the region: pan itself must reach.
    for field, region, axis in (("azimuth", az, "pan"), ("elevation", el, "tilt")):
        try:
            for end in region:
                check_soft_limit(model.axes[axis], end)
        except LimitError as err:
            raise CommandError(f"explore: {field} [{region[0]:g}, {region[1]:g}]: "
                               f"{err}") from None
    return az, el


def validate_empty(command: str, payload: dict[str, Any]) -> None:
    _fields(command, payload, ())


def validate_stop(payload: dict[str, Any]) -> int | None:
    """A stop's ``job``: stop only if that job is the daemon's (a client stopping what it
    started); None, stop whatever runs."""
    _fields("stop", payload, (), ("job",))
    job = payload.get("job")
    if job is not None and (isinstance(job, bool) or not isinstance(job, int) or job < 1):
        raise CommandError(f"stop: job must be a job's number (an integer >= 1), not "
                           f"{show(job)}")
    return job


@dataclass(frozen=True)
class MoveRequest:
    """A move command: ``axes`` the targets (or, ``relative``, the offsets) in degrees;
    ``speed`` a fraction of each axis's configured speed (None: that speed); ``wait``:
    reply when the axes are there (else at once)."""

    axes: dict[str, float]
    relative: bool = False
    speed: float | None = None
    wait: bool = True


def _flag(command: str, payload: dict[str, Any], field: str, default: bool) -> bool:
    value = payload.get(field, default)
    if not isinstance(value, bool):
        raise CommandError(f"{command}: {field} must be true or false, not {show(value)}")
    return value


def check_speed_floor(speed: float | None, axes: Iterable[str], model: HeadModel) -> None:
    """Refuse a move's ``speed`` (a fraction; None: each axis's own) that is below the
    floor of one of the ``axes`` it sends (:attr:`AxisSpec.min_speed_deg_s`: so that a
    move ends)."""
    if speed is None:
        return
    for name in axes:
        axis = model.axes[name]
        if speed * axis.speed_deg_s < axis.min_speed_deg_s:
            raise CommandError(
                f"move: speed {speed:.6g} is too slow for {name}: at least "
                f"{axis.min_speed_deg_s / axis.speed_deg_s:.4g} (its soft range in "
                f"{MAX_MOVE_S:g} s), so that a move ends")


def validate_move(payload: dict[str, Any], model: HeadModel) -> MoveRequest:
    """The request's form (its targets' limits are checked where the present positions
    are known)."""
    _fields("move", payload, ("axes",), ("relative", "speed", "wait"))
    axes = payload["axes"]
    if not isinstance(axes, dict) or not axes:
        raise CommandError(f"move: axes must be an object of axis: degrees, e.g. "
                           f'{{"pan": 10, "tilt": -5}}, not {show(axes)}')
    targets = {}
    for name, value in axes.items():
        if name not in model.axes:
            raise CommandError(f"move: {unknown_axis(shorten(str(name)), model)}")
        targets[name] = _number("move", f"axes.{name}", value)
    speed = None
    if "speed" in payload:
        speed = _number("move", "speed", payload["speed"])
        if not 0.0 < speed <= 1.0:
            raise CommandError(f"move: speed {speed:.6g} must be in (0, 1], a fraction of "
                               "each axis's configured speed")
        check_speed_floor(speed, targets, model)
    return MoveRequest(targets, _flag("move", payload, "relative", False), speed,
                       _flag("move", payload, "wait", True))
