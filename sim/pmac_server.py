"""A PMAC-dialect controller on a pseudo-terminal, backed by :class:`SimHead`, speaking
the built-in dialect or the one it is given (:mod:`headd.drivers.dialect`).

The real ``trc`` driver opens the pty's slave path through pyserial and cannot
tell it from the RS-232 line: the server answers byte for byte, and it takes
as long as the line would (10 bits a byte at the configured baud rate, both
ways), so timings measured against it are real. Fault knobs drop, corrupt,
truncate or delay replies, inject garbage, refuse everything, report impossible
positions, answer one exchange late or not at all, reset the controller, or pull
the cable (close the pty); :meth:`PmacServer.apply_fault` sets them from the
commands of :mod:`headd.sim.faults`.
"""

from __future__ import annotations

import logging
import os
import random
import select
import threading
import time
import tty
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from headd.drivers import pmac
from headd.drivers.dialect import builtin_dialect
from headd.sim.faults import FaultCommand, axes_report
from headd.sim.mechanics import SimCommandError, SimHead

log = logging.getLogger(__name__)

CONTROLLER_TYPE = "PMAC1 TRC-HEAD (headd simulator)"
CONTROLLER_VERSION = "1.17F-sim"
RESET_BANNER = b"\r\nPMAC1 RESET\r\n"
BEYOND_COUNTS = 999999          # what ``beyond`` reports: 5000 deg and more on every axis
# Late wake-ups of the serving thread up to this long are absorbed into the reply's wire
# time; a longer stall (a suspended process) is not made up for by a reply faster than
# the line.
_LATE_S = 0.02
_RATE_ATTRIBUTE = {pmac.JOG_SPEED: "jog_speed", pmac.JOG_ACCEL: "jog_accel"}   # of SimAxis

@dataclass
class FaultKnobs:
    """Faults injected into replies. ``*_rate`` are probabilities per reply (seeded);
    ``*_next`` are one-shot counters that the next replies consume."""

    drop_rate: float = 0.0
    corrupt_rate: float = 0.0
    delay_s: float = 0.0
    drop_next: int = 0
    corrupt_next: int = 0
    truncate_next: int = 0
    error_code: int | None = None    # refuse every line with this code, executing nothing
    beyond: bool = False             # positions read BEYOND_COUNTS
    stale: bool = False              # each line gets the previous line's reply
    silent: bool = False             # no reply at all (the commands still act)
    seed: int = 0
    injected: dict[str, int] = field(default_factory=lambda: {
        "dropped": 0, "corrupted": 0, "truncated": 0, "resets": 0, "disconnects": 0,
        "garbage": 0, "refused": 0, "stale": 0, "silenced": 0})

    def __post_init__(self) -> None:
        self.rng = random.Random(self.seed)

    def clear(self) -> None:
        """Back to a sound controller (the counts of what was injected stay)."""
        self.drop_rate = self.corrupt_rate = self.delay_s = 0.0
        self.drop_next = self.corrupt_next = self.truncate_next = 0
        self.error_code = None
        self.beyond = self.stale = self.silent = False

    def apply(self, command: FaultCommand) -> None:
        """Set the knob that ``command`` names (the line's own, disconnect and reset, are
        the server's)."""
        name, value = command.name, command.value
        if name == "none":
            self.clear()
        elif name == "err":
            self.error_code = int(value or 0)
        elif name in ("beyond", "stale", "silent"):
            setattr(self, name, True)
        elif name in ("drop", "corrupt"):
            setattr(self, f"{name}_rate", float(value or 0.0))

    def active(self) -> list[str]:
        """The faults in force, as the commands that set them."""
        named = [f"err {self.error_code}" if self.error_code is not None else "",
                 "beyond" if self.beyond else "", "stale" if self.stale else "",
                 "silent" if self.silent else "",
                 f"drop {self.drop_rate:g}" if self.drop_rate else "",
                 f"corrupt {self.corrupt_rate:g}" if self.corrupt_rate else "",
                 f"delay {self.delay_s:g}" if self.delay_s else ""]
        return [n for n in named if n]


class PmacServer:
    """Serve the PMAC dialect on a new pty until :meth:`stop`."""

    def __init__(self, head: SimHead, *, baudrate: int = 115200, emulate_line: bool = True,
                 faults: FaultKnobs | None = None, link_path: str | None = None,
                 dialect: pmac.PmacDialect | None = None) -> None:
        self.head = head
        self.dialect = dialect or builtin_dialect()
        self.baudrate = baudrate
        self.emulate_line = emulate_line
        self.faults = faults or FaultKnobs()
        self.link_path = link_path
        self.lines: deque[bytes] = deque(maxlen=1000)
        self.line_count = 0
        self.bytes_in = 0
        self.bytes_out = 0
        self._master: int | None = None
        self._slave: int | None = None
        self._path = ""
        self._running = False
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._previous_reply: bytes | None = None     # for ``stale``
        self._replug: threading.Timer | None = None   # ends a ``disconnect SECONDS``

    # ---- lifecycle ---------------------------------------------------------------------
    @property
    def path(self) -> str:
        """The pty's slave path that a serial client opens."""
        return self._path

    @property
    def port(self) -> str:
        """What a client should open: the stable link if there is one, else the pty."""
        return self.link_path or self._path

    def start(self) -> str:
        self._open_pty()
        self._running = True
        self._thread = threading.Thread(target=self._serve, name="pmac-server", daemon=True)
        self._thread.start()
        return self.port

    def stop(self) -> None:
        self._running = False
        self._cancel_replug()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._close_pty()
        if self.link_path and os.path.islink(self.link_path):
            os.unlink(self.link_path)

    def __enter__(self) -> PmacServer:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _open_pty(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)       # no echo, no CR/NL translation, whoever opens it
        path = os.ttyname(slave)
        if self.link_path:
            tmp = f"{self.link_path}.new"
            if os.path.lexists(tmp):
                os.unlink(tmp)
            os.symlink(path, tmp)
            os.replace(tmp, self.link_path)
        # Connected (the status says so) only once the link leads to the new pty: a
        # client told the cable is back then finds it.
        with self._lock:
            self._master, self._slave, self._path = master, slave, path

    def _close_pty(self) -> None:
        with self._lock:
            fds, self._master, self._slave = (self._master, self._slave), None, None
        for fd in fds:
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass

    # ---- fault knobs that act on the line ----------------------------------------------
    def disconnect(self) -> None:
        """Pull the cable: the client's next read or write fails, and the link is gone
        until the cable is plugged back (as a USB adapter's device goes). Left, it would
        lead to the pty's freed number, the next any program on the machine opens."""
        self.faults.injected["disconnects"] += 1
        if self.link_path and os.path.islink(self.link_path):
            os.unlink(self.link_path)
        self._close_pty()

    def reconnect(self) -> str:
        """Plug the cable back in (a new pty; the link, if any, follows it)."""
        if self._master is None:
            self._open_pty()
        return self.port

    def inject(self, data: bytes) -> None:
        """Send unsolicited bytes to the client (line noise, a banner)."""
        self.faults.injected["garbage"] += 1
        self._write(data)

    def apply_fault(self, command: FaultCommand) -> dict[str, Any]:
        """Act on one command of :mod:`headd.sim.faults`; what is in force afterwards."""
        name = command.name
        self.faults.apply(command)
        if name == "none":
            self._cancel_replug()
            self.reconnect()
        elif name == "disconnect":
            self._cancel_replug()
            self.disconnect()
            self._replug = threading.Timer(float(command.value or 0.0), self.reconnect)
            self._replug.daemon = True
            self._replug.start()
        elif name == "reset":
            self.trigger_reset()
        with self._lock:
            report: dict[str, Any] = {"active": self.faults.active(),
                                      "lines": self.line_count,
                                      "connected": self._master is not None}
            recent = list(self.lines)[-50:]
        if name == "status":
            first = report["lines"] - len(recent) + 1
            report.update(injected=dict(self.faults.injected), axes=axes_report(self.head),
                          last_lines=[[first + i, line.decode("ascii", "replace")]
                                      for i, line in enumerate(recent)])
        return report

    def _cancel_replug(self) -> None:
        timer, self._replug = self._replug, None
        if timer is not None:
            timer.cancel()

    def trigger_reset(self, banner: bool = True) -> None:
        """The controller reboots by itself (power glitch, watchdog)."""
        self.faults.injected["resets"] += 1
        self.head.reset()
        if banner:
            self._write(RESET_BANNER)

    # ---- serving -----------------------------------------------------------------------
    def _serve(self) -> None:
        buf = bytearray()
        line_start = 0.0
        # A line ends at the dialect's end, or at LF as a terminal program may send it.
        clear, ends = self.dialect.clear[0], (self.dialect.line_end[0], 0x0A)
        while self._running:
            master = self._master
            if master is None:
                time.sleep(0.01)
                continue
            try:
                ready, _, _ = select.select([master], [], [], 0.05)
                if not ready:
                    continue
                data = os.read(master, 4096)
            except (OSError, ValueError):
                time.sleep(0.01)     # the pty was closed under us (disconnect)
                continue
            if not data:
                continue
            self.bytes_in += len(data)
            for byte in data:
                if not buf:
                    line_start = time.monotonic()
                if byte == clear:
                    buf.clear()
                elif byte in ends:
                    if buf:
                        self._answer(bytes(buf), line_start)
                        buf.clear()
                else:
                    buf.append(byte)

    def _answer(self, line: bytes, line_start: float) -> None:
        """Execute ``line`` once its last byte would be in (10 bits a byte from its first),
        and write the reply when its last byte would be out: both times counted from the
        line's first byte, so that this thread's own late wake-ups (another thread of the
        process holding the GIL) and the execution do not add to the line's time."""
        with self._lock:
            self.lines.append(line)
            self.line_count += 1
        received = line_start + (len(line) + 1) * 10.0 / self.baudrate
        if self.emulate_line:
            _sleep_until(received)
        faults = self.faults
        if faults.error_code is not None:
            faults.injected["refused"] += 1
            reply: bytes | None = self.dialect.error_reply(faults.error_code)
        else:
            reply = self.execute(line)
        if faults.stale:
            faults.injected["stale"] += 1
            reply, self._previous_reply = self._previous_reply, reply
        else:
            self._previous_reply = reply
        if faults.silent:
            faults.injected["silenced"] += 1
            return
        if reply is None:            # stale, and no line before this one
            return
        if faults.drop_next > 0 or (faults.drop_rate and faults.rng.random() < faults.drop_rate):
            faults.drop_next = max(0, faults.drop_next - 1)
            faults.injected["dropped"] += 1
            return
        if faults.truncate_next > 0:
            faults.truncate_next -= 1
            faults.injected["truncated"] += 1
            reply = reply[:max(1, len(reply) // 2)]
            reply = reply.replace(self.dialect.reply_end, b"")
        if faults.corrupt_next > 0 or (faults.corrupt_rate
                                       and faults.rng.random() < faults.corrupt_rate):
            faults.corrupt_next = max(0, faults.corrupt_next - 1)
            faults.injected["corrupted"] += 1
            # A UART framing error: one byte comes out as high-bit junk.
            i = faults.rng.randrange(len(reply))
            reply = reply[:i] + bytes([faults.rng.randrange(0x80, 0x100)]) + reply[i + 1:]
        if self.emulate_line:
            _sleep_until(max(received, time.monotonic() - _LATE_S) + faults.delay_s
                         + len(reply) * 10.0 / self.baudrate)
        elif faults.delay_s:
            time.sleep(faults.delay_s)
        self._write(reply)

    def _write(self, data: bytes) -> None:
        master = self._master
        if master is None:
            return
        view = memoryview(data)
        try:
            while view:
                n = os.write(master, view)
                view = view[n:]
                self.bytes_out += n
        except OSError as err:
            log.debug("pty write failed: %s", err)

    # ---- the dialect -------------------------------------------------------------------
    def execute(self, line: bytes) -> bytes:
        """Answer one command line: the answers then the reply's end (ACK), or the error
        reply (BEL ERRnnn CR)."""
        try:
            commands = self.dialect.parse_line(line)
        except pmac.LineRefused as err:
            return self.dialect.error_reply(err.code)
        answers: list[str] = []
        with self.head.lock:
            self.head.update()
            try:
                for command in commands:
                    answers.extend(self._execute(command))
            except SimCommandError as err:
                return self.dialect.error_reply(self.dialect.code(err.error))
        return self.dialect.reply(answers)

    def _execute(self, command: pmac.Command) -> list[str]:
        match command:
            case pmac.Reset():
                self.head.reset()
                return []
            case pmac.Identify(what):
                return [CONTROLLER_TYPE if what == pmac.TYPE else CONTROLLER_VERSION]
            case _:
                return self._motor_command(command)

    def _motor_command(self, command: pmac.Command) -> list[str]:
        axis = self.head.axis(command.motor)
        match command:
            case pmac.JogTo(motor, counts):
                axis.jog_to(counts, motor)
            case pmac.JogBy(motor, counts):
                axis.jog_by(counts, motor)
            case pmac.JogStop():
                axis.jog_stop()
            case pmac.Home(motor):
                axis.home(motor)
            case pmac.Kill():
                axis.kill()
            case pmac.SetRate(motor, what, value):
                if value <= 0:
                    raise SimCommandError(pmac.UNKNOWN_COMMAND, motor)
                setattr(axis, _RATE_ATTRIBUTE[what], value)
            case pmac.Query(what=pmac.POSITION):
                return [pmac.format_number(BEYOND_COUNTS if self.faults.beyond
                                           else axis.reported_counts)]
            case pmac.Query(what=pmac.VELOCITY):
                return [f"{axis.velocity_counts_ms:.4f}"]
            case pmac.Query(what=pmac.STATUS_QUERY):
                return [self.dialect.encode_status(axis.status())]
            case pmac.Query(what=what):                 # a jog rate
                return [pmac.format_number(getattr(axis, _RATE_ATTRIBUTE[what]))]
        return []


def _sleep_until(t: float) -> None:
    delay = t - time.monotonic()
    if delay > 0:
        time.sleep(delay)
