"""Axis drives on Modbus (pymodbus): one device id per axis, RTU or TCP.

Each axis is its own drive with the AZ direct-data map of :mod:`headd.drivers.az`. A
move writes the whole direct-data block (target, speed, acceleration, current
and the trigger) to each drive, then reads it back: such drives can ignore a
write silently, so a move is only done when every drive shows the target and
has consumed the trigger. Input bits (ZHOME, STOP, FREE, ALM-RST) are written,
read back, and released. Every request is bounded by the timeout (times
``1 + retries``); pymodbus errors, Modbus exception responses and drive alarms
become the errors of :mod:`headd.drivers.errors` here, at the edge.

RTU ports are opened by pyserial's ``serial_for_url``, so a tty path, a
``spy://`` dump or a ``socket://`` terminal server all work; TCP takes
``host:port``.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from typing import Any

import serial
from pymodbus import FramerType
from pymodbus.client import ModbusSerialClient, ModbusTcpClient
from pymodbus.exceptions import ConnectionException, ModbusException, ModbusIOException

from headd.drivers import az
from headd.drivers.clock import WALL_CLOCK, Clock
from headd.drivers.errors import (
    FaultError,
    HeadError,
    HeadTimeoutError,
    NotAvailableError,
    NotConfiguredError,
    ProtocolError,
)
from headd.drivers.interface import AxisState, ControllerInfo, MotionController, axis_specs
from headd.drivers.model import DEFAULT_POSITION_MARGIN_DEG, AxisSpec, HeadModel
from headd.drivers.tty import TTY_ERRORS

log = logging.getLogger(__name__)

TRANSPORTS = ("rtu", "tcp")
_FAULT_EXCEPTIONS = (4, 6)     # device failure, device busy: the drive's state, not our request
_GATEWAY_EXCEPTIONS = (10, 11)  # a gateway's "no path", "no answer": the line behind it failed


def parse_host_port(text: str) -> tuple[str, int]:
    """``host:port`` for Modbus TCP; a ValueError says what is wrong."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"{text!r} is not host:port (e.g. 127.0.0.1:502)")
    return host.strip("[]"), int(port)


class ModbusController(MotionController):
    backend_name = "modbus"

    def __init__(self, model: HeadModel, *, port: str, transport: str = "rtu",
                 baudrate: int = 115200, parity: str = "E", timeout_s: float = 0.5,
                 retries: int = 1, current_permille: int = az.CURRENT_FULL,
                 clock: Clock = WALL_CLOCK,
                 position_margin_deg: float = DEFAULT_POSITION_MARGIN_DEG) -> None:
        super().__init__(model, clock=clock, position_margin_deg=position_margin_deg)
        if transport not in TRANSPORTS:
            raise NotConfiguredError(f"unknown Modbus transport {transport!r}; allowed: "
                                     f"{', '.join(TRANSPORTS)}")
        if transport == "tcp":
            try:
                self._host, self._tcp_port = parse_host_port(port)
            except ValueError as err:
                raise NotConfiguredError(f"Modbus TCP port: {err}") from None
        self.port = port
        self.transport = transport
        self.baudrate = baudrate
        self.parity = parity
        self.timeout_s = timeout_s
        self.retries = retries
        self.current_permille = current_permille
        self.transactions = 0
        self._client: ModbusSerialClient | ModbusTcpClient | None = None
        # Direct data carries speed and acceleration with every move: set_speed and
        # set_acceleration choose what the next moves carry.
        self._speed_hz = {a.name: _rate(a, a.speed_deg_s) for a in model.axes.values()}
        self._accel_hz_s = {a.name: _rate(a, a.accel_deg_s2) for a in model.axes.values()}

    @property
    def where(self) -> str:
        return f"Modbus {self.transport.upper()} {self.port}"

    # ---- transport ---------------------------------------------------------------------
    def _open_device(self) -> ControllerInfo:
        # pymodbus retries a request itself when no reply comes; that is our ``retries``.
        if self.transport == "tcp":
            client: ModbusSerialClient | ModbusTcpClient = ModbusTcpClient(
                self._host, port=self._tcp_port, timeout=self.timeout_s, retries=self.retries,
                reconnect_delay=0)
        else:
            client = ModbusSerialClient(self.port, framer=FramerType.RTU,
                                        baudrate=self.baudrate, parity=self.parity,
                                        bytesize=8, stopbits=1, timeout=self.timeout_s,
                                        retries=self.retries, reconnect_delay=0)
        if not client.connect():
            client.close()
            if self.transport == "tcp":
                raise NotAvailableError(f"cannot connect to {self.where} within "
                                        f"{self.timeout_s:g} s (is a server listening there?)")
            raise NotAvailableError(f"cannot open serial port {self.port}: "
                                    f"{self._why_serial_fails()}")
        self._client = client
        first = next(iter(self.model.axes.values()))
        try:
            self._read(first, *az.STATUS, "the driver status")
        except HeadTimeoutError as err:
            self._close_device()
            raise HeadTimeoutError(f"no drive answered on {self.where} within "
                                   f"{self.timeout_s:g} s{self._tries()} (device "
                                   f"{first.motor}, {first.name})", axis=first.name) from err
        except HeadError:
            self._close_device()
            raise
        devices = {a.name: a.motor for a in self.model.axes.values()}
        extra: dict[str, Any] = {"transport": self.transport, "devices": devices}
        if self.transport == "rtu":
            extra.update(baudrate=self.baudrate, parity=self.parity)
        return ControllerInfo(backend="modbus", model="AZ direct-data drives", version="",
                              port=self.port, extra=extra)

    def _tries(self) -> str:
        return f", {1 + self.retries} tries" if self.retries else ""

    def _why_serial_fails(self) -> str:
        """pymodbus only logs why a port did not open: open it once more to say why."""
        if "://" not in self.port and not os.path.exists(self.port):
            return "no such device"
        try:
            serial.serial_for_url(self.port, baudrate=self.baudrate, parity=self.parity,
                                  timeout=0, exclusive=True).close()
        except (*TTY_ERRORS, ValueError) as err:
            hint = (" (a pseudo-terminal takes parity N only)"
                    if self.parity != "N" and os.path.realpath(self.port).startswith("/dev/pts/")
                    else "")
            return f"{err}{hint}"
        return "it did not open (busy?)"

    def _close_device(self) -> None:
        client, self._client = self._client, None
        if client is not None:
            try:
                client.close()
            except OSError as err:
                log.warning("closing %s: %s", self.where, err)

    def _request(self, axis: AxisSpec, what: str, call: Callable[..., Any], *args: Any,
                 **kwargs: Any) -> Any:
        """One Modbus request to ``axis``'s drive, its failures in our error hierarchy."""
        client = self._client
        if client is None:
            raise NotAvailableError(f"{self.where} is not open", axis=axis.name)
        drive = f"drive {axis.motor} ({axis.name})"
        try:
            reply = call(client, *args, device_id=axis.motor, **kwargs)
        except ModbusIOException as err:
            if "no response" in str(err).lower():
                raise HeadTimeoutError(f"{drive} did not answer {what} within "
                                       f"{self.timeout_s:g} s{self._tries()} on {self.where}",
                                       axis=axis.name) from err
            raise ProtocolError(f"{drive}: bad reply to {what}: {err}", axis=axis.name) from err
        except ConnectionException as err:
            raise NotAvailableError(f"{self.where} lost: {err}", axis=axis.name) from err
        except (ModbusException, OSError) as err:
            raise ProtocolError(f"{drive}: {what} failed: {err}", axis=axis.name) from err
        self.transactions += 1
        if reply.isError():
            code = int(getattr(reply, "exception_code", 0))
            if code in _GATEWAY_EXCEPTIONS:
                raise HeadTimeoutError(f"{drive} did not answer {what}: the gateway answered "
                                       f"Modbus exception {code} ({az.EXCEPTION_TEXT[code]})",
                                       axis=axis.name, code=code)
            cls = FaultError if code in _FAULT_EXCEPTIONS else ProtocolError
            raise cls(f"{drive} refused {what}: Modbus exception {code} "
                      f"({az.EXCEPTION_TEXT.get(code, 'unknown')})", axis=axis.name, code=code,
                      raw=bytes([axis.motor, reply.function_code & 0xFF, code]))
        return reply

    def _read(self, axis: AxisSpec, start: int, count: int, what: str) -> list[int]:
        reply = self._request(axis, f"the read of {what}", _read_holding, start, count)
        regs = list(reply.registers)
        if len(regs) != count:
            raise ProtocolError(f"drive {axis.motor} ({axis.name}): {len(regs)} registers "
                                f"for {what}, asked {count}", axis=axis.name)
        return regs

    def _write(self, axis: AxisSpec, start: int, values: list[int], what: str) -> None:
        self._request(axis, what, _write_registers, start, values)

    # ---- the interface -----------------------------------------------------------------
    def _read_states(self) -> dict[str, AxisState]:
        return {a.name: self._read_axis(a) for a in self.model.axes.values()}

    def _read_axis(self, axis: AxisSpec) -> AxisState:
        status = self._read(axis, *az.STATUS, "the driver status")
        feedback = self._read(axis, *az.FEEDBACK, "the feedback")
        inputs = az.value_at(status, az.STATUS[0], "driver_input")
        outputs = az.value_at(status, az.STATUS[0], "driver_output")
        alarm = az.value_at(status, az.STATUS[0], "alarm")
        steps = az.value_at(feedback, az.FEEDBACK[0], "feedback_position")
        speed = az.value_at(feedback, az.FEEDBACK[0], "feedback_speed")
        faulted = bool(outputs & az.OUTPUT_ALM)
        return AxisState(
            position_deg=axis.to_deg(steps),
            velocity_deg_s=axis.to_deg(speed),
            in_position=bool(outputs & az.OUTPUT_IN_POS),
            homed=bool(outputs & az.OUTPUT_HOME_END),
            enabled=not inputs & az.INPUT_FREE and not faulted,
            fault=faulted,
            fault_reason=az.alarm_text(alarm) if faulted else None,
        )

    def _move_absolute(self, targets: dict[AxisSpec, float]) -> None:
        sent: dict[AxisSpec, list[int]] = {}
        try:
            # All triggers first, then all read-backs: the axes start together.
            for axis, deg in targets.items():
                data = az.block(*az.DIRECT_DATA, {
                    "operation_type": az.OPERATION_ABSOLUTE,
                    "target_position": round(axis.to_counts(deg)),
                    "speed": self._speed_hz[axis.name],
                    "acceleration": self._accel_hz_s[axis.name],
                    "deceleration": self._accel_hz_s[axis.name],
                    "current": self.current_permille,
                    "trigger": az.TRIGGER_START})
                self._write(axis, az.DIRECT_DATA[0], data, f"the move to {deg:.4f} deg")
                sent[axis] = data
            for axis, data in sent.items():
                self._confirm_move(axis, data, targets[axis])
        except HeadError:
            # No partial multi-axis move is left running: every axis asked, since a drive
            # may have taken its write though the reply was lost.
            self._stop_quietly(list(targets))
            raise

    def _confirm_move(self, axis: AxisSpec, data: list[int], deg: float) -> None:
        regs = self._read(axis, *az.CONFIRM, "the move's read-back")
        start = az.CONFIRM[0]
        outputs = az.value_at(regs, start, "driver_output")
        drive = f"drive {axis.motor} ({axis.name})"
        if outputs & az.OUTPUT_ALM:
            code = az.value_at(regs, start, "alarm")
            raise FaultError(f"{drive} did not move to {deg:.4f} deg: {az.alarm_text(code)}",
                             axis=axis.name, code=code)
        if az.value_at(regs, start, "driver_input") & az.INPUT_FREE:
            raise FaultError(f"{drive} did not move to {deg:.4f} deg: the motor is free "
                             "(not excited); stop the axis to excite it", axis=axis.name)
        trigger = az.REGISTERS["trigger"].address - start
        if regs[:trigger] != data[:trigger] or regs[trigger:trigger + 2] != [0, 0]:
            target = az.value_at(regs, start, "target_position")
            raise ProtocolError(f"{drive} ignored the move to {deg:.4f} deg (reads back "
                                f"target {target} steps, trigger "
                                f"{az.value_at(regs, start, 'trigger')})", axis=axis.name)

    def _set_speeds(self, speeds: dict[AxisSpec, float]) -> None:
        for axis, v in speeds.items():
            self._speed_hz[axis.name] = _rate(axis, v)

    def _set_accelerations(self, accels: dict[AxisSpec, float]) -> None:
        for axis, v in accels.items():
            self._accel_hz_s[axis.name] = _rate(axis, v)

    def _pulse(self, axes: list[AxisSpec], bit: int, what: str, *, hold: bool = False) -> None:
        """Set an input bit on each drive and read it back; then release it (all bits
        off) unless ``hold``. Each drive on its own: one that does not answer must not
        keep the others from getting (above all) STOP; the first error is raised at the
        end."""
        address = az.REGISTERS["driver_input"].address
        first: HeadError | None = None
        taken = []
        for axis in axes:
            try:
                self._write(axis, address, az.words(bit), what)
                taken.append(axis)
            except HeadError as err:
                first = first or err
        for axis in list(taken):
            try:
                got = az.value_at(self._read(axis, address, 2, f"the {what} read-back"),
                                  address, "driver_input")
                if got != bit:
                    raise ProtocolError(f"drive {axis.motor} ({axis.name}) ignored {what} "
                                        f"(driver input reads back 0x{got:X})", axis=axis.name)
            except HeadError as err:
                first = first or err
        if not hold:
            for axis in taken:
                try:
                    self._write(axis, address, az.words(0), f"the release of {what}")
                except HeadError as err:
                    first = first or err
        if first is not None:
            raise first

    def _home_axes(self, axes: list[AxisSpec]) -> None:
        self._pulse(axes, az.INPUT_ZHOME, "ZHOME")

    def _stop_axes(self, axes: list[AxisSpec]) -> None:
        # STOP also clears FREE: a stopped axis holds its position, excited.
        self._pulse(axes, az.INPUT_STOP, "STOP")

    def _kill_axes(self, axes: list[AxisSpec]) -> None:
        self._pulse(axes, az.INPUT_FREE, "FREE", hold=True)

    def _stop_quietly(self, axes: list[AxisSpec]) -> None:
        for axis in axes:
            try:
                self._stop_axes([axis])
            except HeadError as err:
                log.warning("could not stop %s after a failed move: %s", axis.name, err)

    def reset_alarms(self, axes: list[str] | None = None) -> None:
        """ALM-RST: clear the drives' alarms (the cause must be gone). The axes hold."""
        with self._lock:
            self._require_open()
            self._pulse(axis_specs(self.model, axes), az.INPUT_ALM_RST, "ALM-RST")


def _rate(axis: AxisSpec, per_deg: float) -> int:
    """deg/s (or deg/s²) as the drive's whole Hz (Hz/s), at least 1."""
    return max(1, round(abs(axis.to_counts(per_deg))))


def _read_holding(client: Any, start: int, count: int, *, device_id: int) -> Any:
    return client.read_holding_registers(start, count=count, device_id=device_id)


def _write_registers(client: Any, start: int, values: list[int], *, device_id: int) -> Any:
    return client.write_registers(start, values, device_id=device_id)
