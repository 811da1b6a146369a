"""The TRC BiSight/UniSight controller over RS-232, in the PMAC dialect (the built-in
one, or the lab's own: :mod:`headd.drivers.dialect`).

Opened with ``serial.serial_for_url`` so a tty path, a ``spy://`` traffic dump
and ``socket://`` all work. One lock per transaction; the input is flushed
before each request; replies are framed by ACK/BEL, never by sleeping. Every
read is bounded by the configured timeout, so no call hangs. Each reply is
checked against its request — the number of answers and the form of each — so
that a reply meant for another request (a controller an exchange behind) is an
error, not data; nothing is added to the line for it.
"""

from __future__ import annotations

import logging
import threading
import time

import serial

from headd.drivers import pmac
from headd.drivers.clock import WALL_CLOCK, Clock
from headd.drivers.dialect import builtin_dialect
from headd.drivers.errors import (
    HeadError,
    HeadTimeoutError,
    LimitError,
    NotAvailableError,
    ProtocolError,
    RefusedQueryError,
    StaleReplyError,
)
from headd.drivers.interface import AxisState, ControllerInfo, MotionController, fault_reason
from headd.drivers.model import DEFAULT_POSITION_MARGIN_DEG, AxisSpec, HeadModel
from headd.drivers.tty import TTY_ERRORS

log = logging.getLogger(__name__)

# pyserial's own read timeout: how often the framing loop looks at its deadline.
_POLL_S = 0.02


class TrcController(MotionController):
    backend_name = "trc"
    serial_line = True

    def __init__(self, model: HeadModel, *, port: str, baudrate: int = 115200,
                 timeout_s: float = 0.5, retries: int = 1, clock: Clock = WALL_CLOCK,
                 position_margin_deg: float = DEFAULT_POSITION_MARGIN_DEG,
                 dialect: pmac.PmacDialect | None = None) -> None:
        super().__init__(model, clock=clock, position_margin_deg=position_margin_deg)
        self.dialect = dialect or builtin_dialect()
        # An unknown command or illegal character in a line this driver formed: noise
        # reached the controller.
        self._noise_codes = (None, self.dialect.code(pmac.UNKNOWN_COMMAND),
                             self.dialect.code(pmac.ILLEGAL_CHARACTER))
        self.port = port
        self.baudrate = baudrate
        self.timeout_s = timeout_s
        self.retries = retries
        self.transactions = 0
        self.failed_transactions = 0
        self._serial: serial.SerialBase | None = None
        self._io_lock = threading.Lock()
        self._dirty = False          # the last transaction failed: resynchronise first
        self._motor_axis = {a.motor: a for a in model.axes.values()}
        # Each set of motors' state query, its queries in the order of their answers and
        # their forms, made once: a vergence cycle reads one axis every frame.
        self._state_reads: dict[tuple[tuple[int, ...], tuple[str, ...]],
                                tuple[str, tuple[pmac.Query, ...], tuple[str, ...]]] = {}
        self._verify_turn = 1        # which of TYPE, VERSION the last link check asked

    # ---- transport ---------------------------------------------------------------------
    def _open_device(self) -> ControllerInfo:
        try:
            self._serial = serial.serial_for_url(
                self.port, baudrate=self.baudrate, timeout=min(_POLL_S, self.timeout_s),
                write_timeout=self.timeout_s, exclusive=True)
        except (*TTY_ERRORS, ValueError) as err:
            raise NotAvailableError(f"cannot open serial port {self.port}: {err}") from err
        try:
            model, version = self.transact(self.dialect.format_line(_IDENTIFY),
                                           forms=(pmac.TEXT, pmac.TEXT), query=True)
        except HeadTimeoutError as err:
            self._close_device()
            raise HeadTimeoutError(f"no controller answered on {self.port} within "
                                   f"{self.timeout_s:g} s (sent its identification, "
                                   f"{self.dialect.format_line(_IDENTIFY)!r})",
                                   raw=err.raw) from err
        except HeadError:
            self._close_device()
            raise
        return ControllerInfo(backend="trc", model=model.strip(), version=version.strip(),
                              port=self.port, extra={"baudrate": self.baudrate})

    def _close_device(self) -> None:
        ser, self._serial = self._serial, None
        if ser is not None:
            try:
                ser.close()
            except TTY_ERRORS as err:
                log.warning("closing %s: %s", self.port, err)

    def transact(self, line: str, answers: int = 0, *, idempotent: bool = True,
                 query: bool = False, forms: tuple[str, ...] | None = None) -> list[str]:
        """Send one command line and return its answers; retried (after a resync) when
        it timed out or came back garbled, if re-sending it is harmless. ``forms`` (one
        of ``pmac.NUMBER``, ``STATUS``, ``TEXT`` per answer) gives the number and form
        of the answers; ``query``: the line only asks, so a refusal is never legitimate
        (:class:`RefusedQueryError`)."""
        if forms is not None:
            answers = len(forms)
        attempts = 1 + (self.retries if idempotent else 0)
        for attempt in range(attempts):
            try:
                return self._transact_once(line, answers, forms, query)
            except StaleReplyError:
                # Never re-sent: a controller an exchange behind would answer the copy
                # with the first one's reply, and the copy would pass.
                self.failed_transactions += 1
                raise
            except (HeadTimeoutError, ProtocolError) as err:
                self.failed_transactions += 1
                # Noise codes are retried; the others are the controller's state (killed,
                # busy): never retried.
                if err.code not in self._noise_codes or attempt == attempts - 1:
                    raise
                log.debug("retrying %r after %s", line, err)
        raise AssertionError("unreachable")

    def _transact_once(self, line: str, answers: int, forms: tuple[str, ...] | None,
                       query: bool) -> list[str]:
        with self._io_lock:
            ser = self._serial
            if ser is None:
                raise NotAvailableError(f"serial port {self.port} is not open")
            request = line.encode("ascii") + self.dialect.line_end
            sent, reply = False, bytearray()
            try:
                if self._dirty:
                    # Drop whatever partial command the controller may hold.
                    ser.write(self.dialect.clear)
                    ser.flush()
                    self._drain(ser)
                ser.reset_input_buffer()
                ser.write(request)
                sent = True
                raw = self._read_reply(ser, line, reply)
            except TTY_ERRORS as err:
                self._dirty = True
                raise NotAvailableError(f"serial link {self.port} lost: {err}") from err
            except HeadError:
                self._dirty = True
                raise
            except BaseException:
                # A signal's exception (headd.cli.signals) while the controller answers:
                # the rest of its reply taken off the line first, or the stop sent next
                # would read it as its own.
                self._dirty = True
                if sent:
                    self._discard_reply(ser, line, reply)
                raise
            self.transactions += 1
            self._dirty = False
            parsed = self.dialect.parse_reply(raw)
            assert parsed is not None
            got, code = parsed
            if code is not None:
                self._dirty = code in self._noise_codes
                refusal = f"ERR{code:03d} {self.dialect.error_text(code)}"
                if query:
                    raise RefusedQueryError(f"controller refused the query {line!r}: {refusal}",
                                            refusal=refusal, axis=self._axis_of(line),
                                            raw=raw, code=code)
                cls = self.dialect.error_class(code)
                raise cls(f"controller refused {line!r}: {refusal}",
                          axis=self._axis_of(line), raw=raw, code=code)
            misfit = _misfit(self.dialect, got, answers, forms)
            if misfit is not None:
                self._dirty = True          # the late reply may still come: drain it first
                raise StaleReplyError(f"the reply to {line!r} does not fit it: {misfit} "
                                      "(a reply to another request?)",
                                      axis=self._axis_of(line), raw=raw)
            return got

    # The line's deadlines are real time whatever the injected clock: a lockstep clock
    # does not move while a read blocks.
    def _read_reply(self, ser: serial.SerialBase, line: str, buf: bytearray) -> bytes:
        """The reply to ``line``, read into ``buf`` (which keeps what came of it if the
        read is cut short)."""
        deadline = time.monotonic() + self.timeout_s
        while True:
            chunk = ser.read(max(1, ser.in_waiting))
            if chunk:
                buf += chunk
                if self.dialect.parse_reply(bytes(buf)) is not None:   # raises on garbage
                    return bytes(buf)
            if time.monotonic() >= deadline:
                raise HeadTimeoutError(f"no complete reply to {line!r} within {self.timeout_s:g} s",
                                       axis=self._axis_of(line), raw=bytes(buf) or None)

    def _discard_reply(self, ser: serial.SerialBase, line: str, begun: bytearray) -> None:
        """Read the reply to ``line`` to its end (within the timeout), on from what of it
        had come (``begun``: a reply read from its middle could look unfinished, an error's
        without its <BEL>), and drop it."""
        try:
            self._read_reply(ser, line, begun)
        except (HeadError, *TTY_ERRORS) as err:
            log.debug("the reply to the interrupted %r: %s", line, err)

    def _drain(self, ser: serial.SerialBase) -> None:
        """Wait until the line is quiet (a late reply has arrived), then discard it.
        Quiet means 50 ms without a byte: a signal that lands between a request's write
        and its marking as sent leaves its reply in flight undiscarded, and on a loaded
        machine the simulated controller answered later than the 10 ms (40 characters'
        time at 38400 baud) this waited before, so the stop sent next read the query's
        12 answers as its own (tests/headd/calibration/test_interrupt.py, once in a full
        suite run)."""
        quiet_s = max(0.05, 40 * 10.0 / self.baudrate)
        deadline = time.monotonic() + self.timeout_s
        ser.reset_input_buffer()
        saved = ser.timeout
        ser.timeout = quiet_s
        try:
            while ser.read(4096) and time.monotonic() < deadline:
                pass
        finally:
            ser.timeout = saved

    def _axis_of(self, line: str) -> str | None:
        """The axis a command line concerns, when it concerns exactly one."""
        try:
            commands = self.dialect.parse_line(line)
        except pmac.LineRefused:
            return None
        motors = {m for c in commands if (m := getattr(c, "motor", None)) is not None}
        if len(motors) == 1 and (motor := motors.pop()) in self._motor_axis:
            return self._motor_axis[motor].name
        return None

    # ---- the interface -----------------------------------------------------------------
    def _read_states(self) -> dict[str, AxisState]:
        return self._read_motors(sorted(self._motor_axis))

    def _read_axis_states(self, axes: list[AxisSpec]) -> dict[str, AxisState]:
        return self._read_motors(sorted(a.motor for a in axes))

    def _read_axis_positions(self, axes: list[AxisSpec]) -> dict[str, float]:
        """Only the positions of ``axes``: ``#3P``, 9 bytes on the line where the full
        state (``#3PV?``) is about 30 (a vergence cycle's read between its full ones)."""
        motors = sorted(a.motor for a in axes)
        asked, answers = self._query(motors, pmac.POSITION_ONLY)
        return {self._motor_axis[q.motor].name: self._motor_axis[q.motor].to_deg(float(a))
                for q, a in zip(asked, answers, strict=True)}

    def _query(self, motors: list[int],
               what: tuple[str, ...]) -> tuple[tuple[pmac.Query, ...], list[str]]:
        """The queries of ``what`` of each of ``motors`` (their line made once and kept: a
        vergence cycle reads one axis every frame) and their answers, in that order."""
        key = (tuple(motors), what)
        if key not in self._state_reads:
            query, asked = self.dialect.state_query(motors, what)
            self._state_reads[key] = (query, tuple(asked),
                                      tuple(pmac.ANSWER_FORM[q.what] for q in asked))
        query, asked, forms = self._state_reads[key]
        # Each answer's form is checked in transact: the callers' conversions cannot fail.
        return asked, self.transact(query, forms=forms, query=True)

    def _read_motors(self, motors: list[int]) -> dict[str, AxisState]:
        asked, answers = self._query(motors, pmac.STATE_QUERIES)
        got: dict[int, dict[str, str]] = {m: {} for m in motors}
        for q, answer in zip(asked, answers, strict=True):
            got[q.motor][q.what] = answer
        states: dict[str, AxisState] = {}
        for motor in motors:
            axis = self._motor_axis[motor]
            counts = float(got[motor][pmac.POSITION])
            velocity = float(got[motor][pmac.VELOCITY])       # counts/ms
            status = self.dialect.decode_status(got[motor][pmac.STATUS_QUERY])
            reason = fault_reason(status.fatal_following_error, status.negative_limit,
                                  status.positive_limit)
            states[axis.name] = AxisState(
                position_deg=axis.to_deg(counts),
                velocity_deg_s=axis.to_deg(velocity * 1000.0),
                in_position=status.in_position,
                homed=status.home_complete,
                enabled=status.amplifier_enabled and not status.open_loop,
                negative_limit=status.negative_limit,
                positive_limit=status.positive_limit,
                fault=status.fatal_following_error,
                fault_reason=reason,
            )
        return states

    def _move_absolute(self, targets: dict[AxisSpec, float]) -> None:
        self.transact(self.dialect.format_line(pmac.JogTo(a.motor, round(a.to_counts(d), 4))
                                               for a, d in targets.items()))

    def _set_speeds(self, speeds: dict[AxisSpec, float]) -> None:
        self._set_rates(pmac.JOG_SPEED, {a: abs(a.to_counts(v)) / 1e3
                                         for a, v in speeds.items()})

    def _set_accelerations(self, accels: dict[AxisSpec, float]) -> None:
        self._set_rates(pmac.JOG_ACCEL, {a: abs(a.to_counts(v)) / 1e6
                                         for a, v in accels.items()})

    def _set_rates(self, what: str, rates: dict[AxisSpec, float]) -> None:
        """Rates in counts/ms (or /ms^2); one the dialect cannot write is refused before
        anything is sent."""
        try:
            line = self.dialect.format_line(pmac.SetRate(a.motor, what, r)
                                            for a, r in rates.items())
        except ValueError as err:
            raise LimitError(f"cannot set {what}: {err}") from None
        self.transact(line)

    def _home_axes(self, axes: list[AxisSpec]) -> None:
        self.transact(self.dialect.format_line(pmac.Home(a.motor) for a in axes),
                      idempotent=False)

    def _stop_axes(self, axes: list[AxisSpec]) -> None:
        self.transact(self.dialect.format_line(pmac.JogStop(a.motor) for a in axes))

    def _kill_axes(self, axes: list[AxisSpec]) -> None:
        self.transact(self.dialect.format_line(pmac.Kill(a.motor) for a in axes))

    def _verify(self) -> None:
        """TYPE and VERSION in turn, the answer checked against what the controller said
        when it was opened: one exchange behind, it answers each with the reply to the
        line before — the other query, or a state read — never with this one's. (The same
        query twice would pass: the second gets the first one's reply.)"""
        assert self.info is not None
        self._verify_turn ^= 1
        query = self.dialect.format(_IDENTIFY[self._verify_turn])
        expected = (self.info.model, self.info.version)[self._verify_turn]
        (answer,) = self.transact(query, forms=(pmac.TEXT,), query=True)
        if answer.strip() != expected:
            self._dirty = True
            self.failed_transactions += 1
            raise StaleReplyError(f"the controller answered {query} with {answer.strip()!r}, "
                                  f"not {expected!r} as when it was opened (a reply to "
                                  "another request?)", raw=answer.encode())

    def reset_controller(self) -> None:
        """``$$$`` (the dialect's reset): reboot the controller. Homing is lost; re-home
        afterwards."""
        self.transact(self.dialect.format(pmac.Reset()), idempotent=False)


_IDENTIFY = (pmac.Identify(pmac.TYPE), pmac.Identify(pmac.VERSION))


def _misfit(dialect: pmac.PmacDialect, got: list[str], answers: int,
            forms: tuple[str, ...] | None) -> str | None:
    """Why the answers ``got`` cannot be the reply asked for, or None."""
    if len(got) != answers:
        return f"{len(got)} answers, expected {answers}"
    # No forms: nothing to check the answers against but their number, above.
    for i, (form, answer) in enumerate(zip(forms or (), got, strict=False)):
        if not dialect.answer_fits(form, answer):
            return f"answer {i + 1} {answer!r} is not a {form}"
    return None
