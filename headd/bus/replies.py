"""The daemon's replies in words a person reads (docs/messages.md has them as JSON): the
status as a short table, what a fixation measured and, when it is not the direction asked,
why; a move, a homing, a stop, an exploration started, each in a line or two. ``headd``'s
client commands print these (``--json``: the reply itself), and a ROS 2 service's reply
says the same (:func:`summary`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from headd.bus.messages import shorten

# Within this, a fixation is where it was asked (the reply's angles have 4 decimals, a
# person reads 2).
SAME_DIRECTION_DEG = 0.005


def axes_line(axes: Mapping[str, Mapping[str, Any]]) -> str:
    """``pan 0.000, tilt -5.000 deg``: the axes of a reply where they are."""
    return ", ".join(f"{n} {a['position_deg']:.3f}" for n, a in axes.items()) + " deg"


def summary(command: str, body: dict[str, Any]) -> str:
    """What a command did, in a line (a ROS 2 service reply's ``message``)."""
    if command == "home":
        return f"homed: {axes_line(body['axes'])}"
    if command == "stop":
        done = f"stopped (was {body.get('was')})" if body.get("stopped") else "nothing stopped"
        return done + (f"; {body['note']}" if body.get("note") else "")
    if command == "explore":
        return (f"exploring (job {body['job']}): azimuth {body['azimuth']}, elevation "
                f"{body['elevation']} deg; each point comes out on depth_point")
    return shorten(str(body), 200)


# ---- move ---------------------------------------------------------------------------------
def axis_trouble(axis: Mapping[str, Any], homed_shown: bool = False) -> str:
    """What is wrong with an axis, in words ('' when nothing); ``homed_shown``: not that
    it is unhomed (a column of its own says it)."""
    said = []
    if axis.get("fault"):
        said.append(f"fault: {axis.get('fault_reason') or 'unknown'}")
    if axis.get("limit"):
        said.append(f"{axis['limit']} limit switch")
    if not homed_shown and not axis.get("homed", True):
        said.append("not homed")
    if not axis.get("enabled", True):
        said.append("disabled")
    return ", ".join(said)


def move_lines(reply: dict[str, Any], asked: Mapping[str, float] | None = None,
               relative: bool = False) -> list[str]:
    """A move's reply: where the axes are (waited for), or the job started (not)."""
    if "targets_deg" in reply:                        # "wait": false
        targets = ", ".join(f"{n} to {v:.3f}" for n, v in reply["targets_deg"].items())
        return [f"move job {reply['job']} started: {targets} deg (not waited for; headd "
                "status shows where the axes are)"]
    axes = reply.get("axes", {})
    lines = [f"moved: {axes_line(axes)}" if axes else "moved: no axis"]
    for name, axis in axes.items():
        trouble = axis_trouble(axis)
        if not axis.get("in_position", True):
            trouble = ", ".join(x for x in ("not in position", trouble) if x)
        if trouble:
            lines.append(f"  {name}: {trouble}")
    if asked and not relative:
        off = [f"{n} {axes[n]['position_deg']:.3f} (asked {v:g})" for n, v in asked.items()
               if n in axes and axes[n].get("in_position", True)
               and abs(axes[n]["position_deg"] - v) >= 0.001]
        if off:
            lines.append("  not where asked, within the axes' in-position band: "
                         + ", ".join(off))
    return lines


# ---- fixate -------------------------------------------------------------------------------
def right_line_of_sight(joints: Mapping[str, float]) -> tuple[float, float]:
    """(azimuth, elevation) of the right camera's optical axis at these angles (pan, tilt,
    right vergence; an axis missing at 0): what a fixation aims at the direction asked."""
    # Here, as below: a client that fixates nothing starts without numpy.
    import numpy as np

    from headd.drivers.kinematics import direction_angles, head_rotation, rot_y

    axis = (head_rotation(joints.get("pan", 0.0), joints.get("tilt", 0.0))
            @ rot_y(-joints.get("right_vergence", 0.0)) @ np.array([0.0, 0.0, 1.0]))
    return direction_angles(axis)


def _angle_deg(a: tuple[float, float], b: tuple[float, float]) -> float:
    import numpy as np

    from headd.drivers.kinematics import direction_of

    cos = float(np.dot(direction_of(*a), direction_of(*b)))
    return math.degrees(math.acos(max(-1.0, min(1.0, cos))))


def depth_words(point: Mapping[str, Any]) -> str:
    """A depth point's depth (headd/depth-point/1) in words: ``Z 3.804 m (fused 3.804 ±
    0.002 m, true 3.805 m)``, the fusion and the truth where the point has them."""
    fused = point.get("fused") or {}
    sigma = fused.get("sigma_mm")
    also = []
    if fused.get("z_mm") is not None:
        also.append(f"fused {fused['z_mm'] / 1000:.3f}"
                    + (f" ± {sigma / 1000:.3f} m" if sigma is not None else " m"))
    if point.get("z_true_mm") is not None:
        also.append(f"true {point['z_true_mm'] / 1000:.3f} m")
    return f"Z {point['z_mm'] / 1000:.3f} m" + (f" ({', '.join(also)})" if also else "")


def fixation_lines(reply: dict[str, Any], asked: tuple[float, float]) -> list[str]:
    """A fixation's reply: where it fixated and the depth there; when that is not the
    direction asked, why (from the reply's own angles)."""
    if "aimed" in reply:                     # a head without vergence: aimed, no depth
        aimed = reply["aimed"]
        return [f"aimed at azimuth {aimed['azimuth_deg']:g}, elevation "
                f"{aimed['elevation_deg']:g} deg: {axes_line(reply.get('axes', {}))} (this "
                "head has no vergence: no depth)"]
    p = reply["point"]
    depth = depth_words(p)
    got = (p["azimuth_deg"], p["elevation_deg"])
    lines = [f"fixated azimuth {got[0]:.2f}, elevation {got[1]:.2f} deg: {depth}; "
             f"{p['cycles']} vergence cycles in {p['seconds']:.2f} s (job {p['job']})"]
    if all(abs(g - a) < SAME_DIRECTION_DEG for g, a in zip(got, asked, strict=True)):
        return lines
    return [*lines, f"not azimuth {asked[0]:g}, elevation {asked[1]:g} as asked: the head "
            "aimed the right camera there and verged the left one onto what it saw;",
            f"  {_why_elsewhere(p, asked)}"]


def _why_elsewhere(point: dict[str, Any], asked: tuple[float, float]) -> str:
    """Why a fixation's direction is not the one asked. The daemon aims the right camera
    along the direction asked and verges the left one onto what it sees there; a depth
    point's direction is from the middle of the baseline (the cyclopean point), which is
    off that line of sight: the parallax is the larger the nearer the point."""
    joints = point.get("joints_deg", {})
    sight = right_line_of_sight(joints)
    parallax = _angle_deg((point["azimuth_deg"], point["elevation_deg"]), sight)
    beside_mm = point["z_mm"] * math.sin(math.radians(parallax))
    said = (f"a depth point's direction is from the middle of the baseline, {beside_mm:.0f} mm "
            f"beside the right camera's line of sight: {parallax:.2f} deg of parallax at "
            f"{point['z_mm'] / 1000:.2f} m")
    if _angle_deg(sight, asked) >= 0.05:
        said += (f"; the right camera looks along azimuth {sight[0]:.2f}, elevation "
                 f"{sight[1]:.2f} (its readings: pan {joints.get('pan', 0.0):.3f}, tilt "
                 f"{joints.get('tilt', 0.0):.3f}, right_vergence "
                 f"{joints.get('right_vergence', 0.0):.3f} deg), not quite the direction asked")
    return said


# ---- status -------------------------------------------------------------------------------
def _yes(flag: object) -> str:
    return "yes" if flag else "no"


def _axis_rows(status: dict[str, Any]) -> list[str]:
    limits = status.get("limits_deg", {})
    rows = [f"{'axis':<15} {'position':>9}  {'soft limits':<14} {'homed':<5}  state"]
    for name, axis in status.get("axes", {}).items():
        low, high = limits.get(name, (math.nan, math.nan))
        speed = axis.get("velocity_deg_s") or 0.0
        state = axis_trouble(axis, homed_shown=True) or (
            f"moving {speed:+.1f} deg/s" if abs(speed) >= 0.05 else
            "in position" if axis.get("in_position") else "settling")
        rows.append(f"{name:<15} {axis['position_deg']:9.3f}  {f'[{low:g}, {high:g}]':<14} "
                    f"{_yes(axis.get('homed')):<5}  {state}")
    if not status.get("axes"):
        rows.append("(no axes read yet: the controller is not open)")
    return rows


def _cameras_line(cameras: dict[str, Any] | None) -> str:
    if cameras is None:
        return "cameras: none"
    skew = cameras.get("skew_s")
    line = (f"cameras: {cameras.get('backend')}, {cameras.get('pairs', 0)} pairs, "
            f"{cameras.get('dropped', 0)} dropped (skew over {cameras.get('max_skew_s')} s), "
            f"last skew {'-' if skew is None else f'{skew:.4f} s'}")
    kept = []
    for side, controls in (cameras.get("controls") or {}).items():
        kept += [f"{side} {name} {c['kept']} (asked {c['asked']})"
                 for name, c in controls.items()
                 if c.get("asked") is not None and c.get("kept") != c.get("asked")]
    return line + ("; not as asked: " + ", ".join(kept) if kept else "")


def _calibration_line(status: dict[str, Any]) -> str:
    if "calibration" not in status:
        return "calibration: (not in this daemon's status)"
    cal = status["calibration"]
    if cal is None:
        return ("calibration: none (the cameras are taken to be the head model's nominal "
                "pinhole camera)" if status.get("cameras") is not None else
                "calibration: none (no cameras)")
    head = "with the head's kinematics" if cal.get("kinematics") else "cameras only"
    made = (f"made on {cal['cameras']}, " if cal.get("cameras") else "made ") + (
        cal.get("date") or "on an unknown date")
    return f"calibration: {cal.get('file')} ({head}; {made})"


def _fault_lines(status: dict[str, Any]) -> list[str]:
    lines = []
    for name in ("fault", "stalled"):
        fault = status.get(name)
        if fault:
            lines.append(f"{name}: {fault.get('reason')} ({fault.get('attempts', 0)} failed "
                         "attempts to recover)")
    r = status.get("recovery") or {}
    if any(r.get(k) for k in ("link_faults", "homing_lost", "stalls", "transient_errors")):
        lines.append(f"since start: {r.get('link_faults', 0)} link faults, "
                     f"{r.get('homing_lost', 0)} homings lost, {r.get('recoveries', 0)} "
                     f"recoveries (longest {r.get('longest_recovery_s', 0):g} s), "
                     f"{r.get('transient_errors', 0)} transient errors, {r.get('stalls', 0)} "
                     "stalls")
    return lines


def status_lines(status: dict[str, Any]) -> list[str]:
    """The ``status`` reply as a short table: the mode and what runs, each axis, the
    cameras, the calibration, faults; at most 25 lines for a four-axis head."""
    controller = status.get("controller") or {}
    model = (controller.get("extra") or {}).get("head_model")
    where = (f"{controller.get('backend')} controller {controller.get('model')!r}"
             + (f" {controller['port']}" if controller.get("port") else "")
             + (f", head model {model}" if model else "")) if controller else "no controller yet"
    job = status.get("job")
    running = "nothing" if job is None else f"{job['kind']} job {job['id']}"
    lines = [f"head {status.get('head')}: {status.get('mode')}, up {status.get('uptime_s', 0):.0f}"
             f" s; {where}",
             f"running: {running} (jobs so far: {status.get('last_job', 0)}); depth points "
             f"measured: {status.get('points', 0)}",
             *_axis_rows(status), _cameras_line(status.get("cameras")),
             _calibration_line(status), *_fault_lines(status)]
    bus = status.get("bus") or {}
    lines.append(f"bus: {bus.get('sent', 0)} samples sent, {bus.get('dropped', 0)} dropped; "
                 f"{bus.get('commands', 0)} commands, {bus.get('refused', 0)} refused")
    return lines
