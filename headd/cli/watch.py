"""``headd watch``: what the daemon publishes, one whole line a sample in words (by kind:
state, vergence, depth point, depth map, camera image), or as JSON (``--json``); and
(``--rate``) each key's messages and bytes a second, like ``ros2 topic hz`` and ``bw``."""

from __future__ import annotations

import argparse
import json
import signal
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from headd.bus.replies import axis_trouble, depth_words
from headd.cli.options import client_of, client_options, positive_float
from headd.cli.output import OutputError

_ENVELOPE = ("schema", "t", "t_mono", "head")


def _joints(joints: dict[str, float] | None) -> str:
    return ", ".join(f"{n} {v:.3f}" for n, v in (joints or {}).items()) + " deg"


def state_line(m: dict[str, Any]) -> str:
    axes = []
    for name, a in m.get("axes", {}).items():
        notes = [f"{a['velocity_deg_s']:+.1f} deg/s"] if abs(a.get("velocity_deg_s") or 0) >= 0.05 \
            else []
        notes += [trouble for trouble in (axis_trouble(a),) if trouble]
        axes.append(f"{name} {a['position_deg']:.3f}" + (f" ({', '.join(notes)})" if notes
                                                          else ""))
    line = f"{m.get('mode')}: {', '.join(axes)} deg"
    if m.get("skew_s") is not None:
        line += f"; skew {m['skew_s']:.4f} s"
    fault = m.get("fault")
    if fault:
        line += f"; fault: {fault.get('reason')} ({fault.get('attempts', 0)} attempts)"
    return line


def vergence_line(m: dict[str, Any]) -> str:
    dc = m.get("dc_px")
    return (f"level {m.get('level')}, Dc {'-' if dc is None else f'{dc:+.2f} px'}, step "
            f"{m.get('command_deg', 0.0):+.4f} deg, {'' if m.get('converged') else 'not '}"
            f"converged; at {_joints(m.get('joints_deg'))}")


def point_line(m: dict[str, Any]) -> str:
    return (f"job {m.get('job')}: azimuth {m['azimuth_deg']:.2f}, elevation "
            f"{m['elevation_deg']:.2f} deg, {depth_words(m)}; {m.get('cycles')} cycles, "
            f"residual {m.get('residual_px', 0.0):+.2f} px")


def map_line(m: dict[str, Any]) -> str:
    views = f"view {m.get('views_done')}/{m['views']}, " if m.get("views") else ""
    line = (f"job {m.get('job')} {m.get('status')}: {views}{len(m.get('cells', []))} cells of "
            f"{m.get('resolution_deg')} deg")
    return line + (f"; {m['outcome']}" if m.get("outcome") else "")


def image_line(m: dict[str, Any]) -> str:
    meta = m.get("attachment") or {}
    if not meta:
        return f"{m.get('encoding')}, {m.get('bytes')} bytes, no metadata"
    return (f"{m.get('encoding')} {meta.get('width')}x{meta.get('height')}, {m.get('bytes')} "
            f"bytes, pair {meta.get('sequence')}; joints ({meta.get('joints_from')}) "
            f"{_joints(meta.get('joints_deg'))}")


# The kinds of sample by the last part of their key (docs/messages.md).
KINDS: dict[str, Callable[[dict[str, Any]], str]] = {
    "state": state_line, "vergence": vergence_line, "depth/point": point_line,
    "depth/map": map_line, "camera/left": image_line, "camera/right": image_line}


def sample_line(key: str, message: dict[str, Any], prefix: str) -> str:
    """One sample in words, whole: its key less ``prefix`` and what it says by its kind
    (a kind not known here, its JSON less the envelope; not JSON, its size)."""
    kind = key.removeprefix(prefix)
    try:
        if kind in KINDS:
            return f"{kind} {KINDS[kind](message)}"
    except (KeyError, TypeError, ValueError, AttributeError):
        pass                                    # another version of the message: as JSON
    if "raw" in message and len(message) == 1:
        return f"{kind} {len(message['raw'].encode())} bytes, not JSON"
    body = {k: v for k, v in message.items() if k not in _ENVELOPE}
    return f"{kind} {json.dumps(body, separators=(',', ':'))}"


class _Printer:
    """``headd watch``'s handler of each sample (on Zenoh's thread): one line, until the
    count is reached or the output cannot be written (kept for the main thread)."""

    def __init__(self, args: argparse.Namespace, done: threading.Event) -> None:
        self.args = args
        self.prefix = f"headd/{args.head}/"
        self.count = 0
        self.done = done
        self.failed: list[OutputError] = []

    def __call__(self, key: str, message: dict) -> None:
        if self.done.is_set():
            return
        try:
            if self.args.json:
                print(json.dumps({"key": key, **message}), flush=True)
            else:
                print(f"{time.strftime('%H:%M:%S')} {sample_line(key, message, self.prefix)}",
                      flush=True)
        except OutputError as err:
            self.failed.append(err)
            self.done.set()
            return
        self.count += 1
        if self.args.count and self.count >= self.args.count:
            self.done.set()


class RateMeter:
    """Each key's samples over the last ``window_s`` seconds (on the caller's clock):
    messages a second as ``ros2 topic hz`` has them (one over the mean period between
    arrivals) and bytes a second as ``ros2 topic bw`` (the bytes over the time since the
    window's first arrival)."""

    def __init__(self, window_s: float = 5.0) -> None:
        self.window_s = window_s
        self._lock = threading.Lock()
        self._arrivals: dict[str, deque[tuple[float, int]]] = {}
        self._totals: dict[str, list[int]] = {}

    def add(self, key: str, size: int, t: float) -> None:
        with self._lock:
            self._arrivals.setdefault(key, deque()).append((t, size))
            total = self._totals.setdefault(key, [0, 0])
            total[0] += 1
            total[1] += size

    def report(self, now: float) -> dict[str, dict[str, Any]]:
        """Per key (sorted): ``messages_s``, ``bytes_s`` and ``mean_bytes`` over the window
        (0 for a key silent in it; ``messages_s`` null for one arrival), and the totals
        since the start."""
        out = {}
        with self._lock:
            for key in sorted(self._arrivals):
                window = self._arrivals[key]
                while window and window[0][0] < now - self.window_s:
                    window.popleft()
                n = len(window)
                size = sum(s for _, s in window)
                span = window[-1][0] - window[0][0] if n else 0.0
                since = now - window[0][0] if n else 0.0
                out[key] = {
                    "messages_s": round((n - 1) / span, 3) if n > 1 and span > 0 else
                    (None if n == 1 else 0.0),
                    "bytes_s": round(size / since, 1) if since > 0 else 0.0,
                    "mean_bytes": round(size / n, 1) if n else None,
                    "messages": self._totals[key][0], "bytes": self._totals[key][1]}
        return out


def _size(n: float) -> str:
    for unit in ("B", "kB", "MB"):
        if abs(n) < 1000 or unit == "MB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    raise AssertionError("unreachable")


def rate_lines(report: dict[str, dict[str, Any]], prefix: str, window_s: float) -> list[str]:
    """A report of :class:`RateMeter` as a table, a row a key."""
    lines = [f"{time.strftime('%H:%M:%S')} {'key':<30} {'msgs/s':>8} {'bytes/s':>10} "
             f"{'mean':>9} {'messages':>9}  (over the last {window_s:g} s)"]
    for key, r in report.items():
        rate = "-" if r["messages_s"] is None else f"{r['messages_s']:.2f}"
        mean = "-" if r["mean_bytes"] is None else _size(r["mean_bytes"])
        lines.append(f"{'':8} {key.removeprefix(prefix):<30} {rate:>8} {_size(r['bytes_s']):>8}"
                     f"/s {mean:>9} {r['messages']:>9}")
    if not report:
        lines.append(f"{'':8} nothing received yet")
    return lines


def watch_rates(args: argparse.Namespace, client: Any, done: threading.Event) -> None:
    """Each ``args.interval`` seconds, the rates of the keys on ``args.keyexpr``, until
    ``done`` (a signal, ``--seconds``) or ``--count`` reports."""
    meter = RateMeter(args.window)
    subscriber = client.subscribe_bytes(
        args.keyexpr or f"headd/{args.head}/**",
        lambda key, data: meter.add(key, len(data), time.monotonic()))
    prefix = f"headd/{args.head}/"
    reports = 0
    try:
        while not done.wait(args.interval):
            report = meter.report(time.monotonic())
            if args.json:
                print(json.dumps({"t": round(time.time(), 3), "window_s": args.window,
                                  "keys": report}), flush=True)
            else:
                print("\n".join(rate_lines(report, prefix, args.window)), flush=True)
            reports += 1
            if args.count and reports >= args.count:
                return
    finally:
        subscriber.undeclare()


def cmd_watch(args: argparse.Namespace) -> int:
    client = client_of(args)
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    if args.seconds is not None:
        timer = threading.Timer(args.seconds, done.set)
        timer.daemon = True
        timer.start()
    try:
        if args.rate:
            watch_rates(args, client, done)
            return 0
        printer = _Printer(args, done)
        subscriber = client.subscribe(args.keyexpr or f"headd/{args.head}/**", printer)
        try:
            done.wait()
        finally:
            subscriber.undeclare()
        if printer.failed:
            raise printer.failed[0]
        return 0
    finally:
        client.close()


def add_commands(sub: Any) -> None:
    p = sub.add_parser("watch", help="print what the daemon publishes, a line a sample (or, "
                       "--rate, each key's rates)")
    p.add_argument("keyexpr", nargs="?", help="default: headd/<head>/**")
    p.add_argument("--json", action="store_true", help="each sample (or rate report) as JSON")
    p.add_argument("--rate", action="store_true", help="each key's messages/s and bytes/s, "
                   "like ros2 topic hz and bw, every --interval seconds")
    p.add_argument("--interval", type=positive_float, default=1.0,
                   help="--rate: seconds between reports (default 1)")
    p.add_argument("--window", type=positive_float, default=5.0,
                   help="--rate: the rates are over this many seconds (default 5)")
    p.add_argument("--count", type=int, help="stop after this many samples (--rate: reports)")
    p.add_argument("--seconds", type=float, help="stop after this long")
    client_options(p)
    p.set_defaults(func=cmd_watch)

