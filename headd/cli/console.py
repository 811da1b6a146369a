"""``headd console``: a person at the TRC controller's port, to bring up a controller whose
dialect differs (docs/dialect.md).

Each line typed on stdin is sent as typed, with the dialect's line end, and nothing else
is ever sent (no identification, no CTRL-X, nothing on an empty line). Each reply is
shown raw, control characters by name (``<ACK>``, ``<BEL>``, ``<CR>``), with the
dialect's reading of it beside it; both directions go to a log file with their times,
made once the port is open. ``quit``, end of input (Ctrl-D) or Ctrl-C ends it.

Nothing typed is checked: the soft limits, the homing and the speed limits are headd's
driver's, and a raw line bypasses them all (``#1J=30000`` jogs motor 1 to 30000 counts
wherever its limit lies). It says so at start.
"""

from __future__ import annotations

import argparse
import sys
import time
from datetime import datetime
from pathlib import Path
from typing import IO, Any

from headd.cli.figures import DEFAULT_OUT
from headd.cli.output import fail
from headd.config import ConfigError, load_config
from headd.drivers import pmac
from headd.drivers.dialect import builtin_dialect
from headd.drivers.errors import ProtocolError

CONTROL_NAMES = ("NUL", "SOH", "STX", "ETX", "EOT", "ENQ", "ACK", "BEL", "BS", "HT", "LF",
                 "VT", "FF", "CR", "SO", "SI", "DLE", "DC1", "DC2", "DC3", "DC4", "NAK", "SYN",
                 "ETB", "CAN", "EM", "SUB", "ESC", "FS", "GS", "RS", "US")
QUIT = ("quit", "exit")
_UNITS = {pmac.POSITION: " counts", pmac.VELOCITY: " counts/ms", pmac.JOG_SPEED: " counts/ms",
          pmac.JOG_ACCEL: " counts/ms^2"}
_POLL_S = 0.02
UNCHECKED = ("nothing typed is checked: a raw line bypasses the soft limits, the homing "
             "and the speed limits (#1J=30000 jogs motor 1 to 30000 counts wherever its "
             "limit lies)")


def visible(data: bytes) -> str:
    """Bytes as text a person can read: control characters by name (``<CR>``), DEL and
    bytes above ASCII in hex (``<xFF>``)."""
    out = []
    for b in data:
        if b < 0x20:
            out.append(f"<{CONTROL_NAMES[b]}>")
        elif b >= 0x7F:
            out.append("<DEL>" if b == 0x7F else f"<x{b:02X}>")
        else:
            out.append(chr(b))
    return "".join(out)


def line_reading(dialect: pmac.PmacDialect, line: str) -> tuple[list[pmac.Command] | None, str]:
    """The commands of a typed line as the dialect reads them (None: it does not), and
    that reading in words."""
    try:
        commands = dialect.parse_line(line)
    except pmac.LineRefused as err:
        return None, f"not in the dialect: {err}"
    return commands, ", ".join(str(c) for c in commands) or "no command"


def reply_reading(dialect: pmac.PmacDialect, commands: list[pmac.Command] | None,
                  raw: bytes) -> str:
    """What a reply says in the dialect, each answer paired with the query it answers."""
    try:
        parsed = dialect.parse_reply(raw)
    except ProtocolError as err:
        return f"not a reply in this dialect: {err.message}"
    if parsed is None:
        return "incomplete: no end of a reply"
    answers, code = parsed
    if code is not None:
        return (f"error {code}: {dialect.error_text(code)} "
                f"({dialect.error_class(code).__name__})")
    asked = [c for c in commands or [] if isinstance(c, (pmac.Query, pmac.Identify))]
    if commands is None or len(asked) != len(answers):
        expected = "" if commands is None else f", the line asks {len(asked)}"
        return f"accepted, {len(answers)} answers{expected}: {answers!r}"
    return "; ".join(_answer_reading(dialect, q, a) for q, a in zip(asked, answers,
                                                                    strict=True)) or "accepted"


def _answer_reading(dialect: pmac.PmacDialect, query: pmac.Query | pmac.Identify,
                    answer: str) -> str:
    label = f"motor {query.motor} {query.what}" if isinstance(query, pmac.Query) else query.what
    form = pmac.ANSWER_FORM[query.what]
    if not dialect.answer_fits(form, answer):
        return f"{label} = {answer!r}, which is not a {form}"
    if form == pmac.STATUS:
        status = dialect.decode_status(answer)
        flags = [f for f in pmac.STATUS_FLAGS if getattr(status, f)]
        return f"{label} = {answer} ({', '.join(flags) or 'no flag set'})"
    return f"{label} = {answer.strip()}{_UNITS.get(query.what, '')}"


class Console:
    """The port, the dialect and the log of one session."""

    def __init__(self, port: Any, dialect: pmac.PmacDialect, log: IO[str],
                 timeout_s: float) -> None:
        self.port = port
        self.dialect = dialect
        self.log = log
        self.timeout_s = timeout_s

    def note(self, direction: str, data: bytes, reading: str) -> str:
        """One exchange's line, logged with its time; what to show."""
        shown = f"{direction} {visible(data)}    {reading}"
        stamp = datetime.now().astimezone().isoformat(timespec="microseconds")
        self.log.write(f"{stamp} {'TX' if direction == '>>' else 'RX'} {visible(data)}"
                       f"    {reading}\n")
        self.log.flush()
        return shown

    def exchange(self, line: str) -> list[str]:
        """Send ``line`` as typed; what to show of it, of what came unasked before it, and
        of its reply."""
        shown = []
        unasked = self.port.read(self.port.in_waiting) if self.port.in_waiting else b""
        if unasked:
            shown.append(self.note("<<", unasked, "(unasked, before the line) "
                                   + reply_reading(self.dialect, None, unasked)))
        commands, reading = line_reading(self.dialect, line)
        data = line.encode("utf-8", "surrogateescape") + self.dialect.line_end
        self.port.write(data)
        self.port.flush()
        shown.append(self.note(">>", data, reading))
        raw = self.read_reply()
        reply = (reply_reading(self.dialect, commands, raw) if raw
                 else f"no reply within {self.timeout_s:g} s")
        shown.append(self.note("<<", raw, reply))
        return shown

    def read_reply(self) -> bytes:
        """What comes back until it is a whole reply, or bytes that cannot be one and then
        a quiet line, or the timeout."""
        deadline = time.monotonic() + self.timeout_s
        quiet_s = max(0.05, 40 * 10.0 / max(self.port.baudrate, 1))
        buf, last = bytearray(), time.monotonic()
        while True:
            chunk = self.port.read(max(1, self.port.in_waiting))
            now = time.monotonic()
            if chunk:
                buf += chunk
                last = now
            if buf:
                try:
                    if self.dialect.parse_reply(bytes(buf)) is not None:
                        return bytes(buf)
                except ProtocolError:
                    if now - last >= quiet_s:
                        return bytes(buf)
            if now >= deadline:
                return bytes(buf)


def default_log() -> Path:
    return Path(DEFAULT_OUT) / f"console-{datetime.now():%Y%m%d-%H%M%S}.log"


def cmd_console(args: argparse.Namespace) -> int:
    import serial

    from headd.backends import motion_dialect
    from headd.drivers.tty import TTY_ERRORS

    config = load_config(args.config)
    m = config.motion
    if m.backend != "trc":
        raise ConfigError(f'motion.backend = "{m.backend}": the console talks to the TRC '
                          'controller; give a config with motion.backend = "trc" and its '
                          "motion.port", key="motion.backend", source=config.source)
    dialect = motion_dialect(config) or builtin_dialect()
    log_path = Path(args.log) if args.log else default_log()
    try:
        port = serial.serial_for_url(m.port, baudrate=m.baudrate, timeout=_POLL_S,
                                     write_timeout=m.timeout_s, exclusive=True)
    except (*TTY_ERRORS, ValueError) as err:
        return fail("console", f"cannot open the motion port {m.port} (motion.port of "
                    f"{config.source}): {err}")
    with port:
        try:          # only now: a port that would not open leaves no empty log behind
            log_path.parent.mkdir(parents=True, exist_ok=True)
            log = log_path.open("a", encoding="utf-8")
        except OSError as err:
            return fail("console", f"cannot write the log {log_path}: {err.strerror or err}")
        with log:
            print(f"headd console: {m.port} at {m.baudrate} baud, in {dialect.source}; each "
                  f"line is sent as typed, with {visible(dialect.line_end)}; quit, Ctrl-D "
                  f"or Ctrl-C ends. Log: {log_path}", flush=True)
            print(f"headd console: {UNCHECKED}", flush=True)
            log.write(f"# headd console on {m.port} at {m.baudrate} baud, {dialect.source}\n")
            try:
                return _session(Console(port, dialect, log, m.timeout_s))
            except TTY_ERRORS as err:
                return fail("console", f"the port {m.port} failed: {err}")


def _session(console: Console) -> int:
    interactive = sys.stdin is not None and sys.stdin.isatty()
    if interactive:
        import readline  # noqa: F401  (line editing and history for input())
    while True:
        try:
            line = input("trc> " if interactive else "")
        except EOFError:
            print()
            return 0
        except KeyboardInterrupt:
            print()
            return 130
        if line.strip().lower() in QUIT:
            return 0
        if not line.strip():
            continue                 # nothing typed: nothing sent
        try:
            for shown in console.exchange(line):
                print(shown, flush=True)
        except KeyboardInterrupt:
            print()
            return 130


def add_commands(sub: Any) -> None:
    p = sub.add_parser("console", help="type raw commands to the TRC controller on the "
                       "config's motion.port and see its raw replies, each beside the "
                       "dialect's reading of it, both directions logged; the lines are "
                       "not checked: they bypass the soft limits",
                       description="Each line typed goes to the TRC controller as typed. "
                       f"{UNCHECKED[0].upper()}{UNCHECKED[1:]}. docs/dialect.md.")
    p.add_argument("--config", required=True, help="config file: motion.port, "
                   "motion.baudrate, motion.timeout_s (the wait for a reply) and "
                   "motion.dialect")
    p.add_argument("--log", metavar="FILE", help="append both directions, with their "
                   f"times, to FILE (default: {DEFAULT_OUT}/console-DATE-TIME.log)")
    p.set_defaults(func=cmd_console)

