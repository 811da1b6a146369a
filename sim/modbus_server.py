"""Simulated AZ-map axis drives on Modbus TCP and RTU (pymodbus), backed by :class:`SimHead`.

One drive per axis, its device id the axis's motor number. A real pymodbus server
answers: TCP on 127.0.0.1, RTU on a pseudo-terminal (a second pty, joined to the
server's by a simulated null-modem cable, is what a client opens). Both serve the
same drives on the same head model as the PMAC server. Each drive keeps its
registers (:mod:`headd.drivers.az`) and acts on what is written: the direct-data trigger
starts a move, input bits act on their rising edge (ZHOME, STOP, FREE, ALM-RST);
the monitors (output bits, alarm, feedback) are computed from the model at each read.
Fault knobs: delay replies, answer with an exception, ignore writes, raise an alarm,
pull the cable; :meth:`ModbusServer.apply_fault` takes the commands of :mod:`headd.sim.faults`
that apply to drives (``MODBUS_COMMANDS``).
"""

from __future__ import annotations

import asyncio
import logging
import os
import select
import threading
import time
import tty
from collections import deque
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from typing import Any

from pymodbus import FramerType
from pymodbus.constants import ExcCodes
from pymodbus.server import ModbusSerialServer, ModbusTcpServer
from pymodbus.simulator import DataType, SimData, SimDevice

from headd.drivers import az
from headd.drivers.errors import NotAvailableError
from headd.sim.faults import MODBUS_COMMANDS, FaultCommand, axes_report, refuse_unsimulated
from headd.sim.mechanics import SimAxis, SimCommandError, SimHead

log = logging.getLogger(__name__)

_READ_ONLY_FROM = az.REGISTERS["driver_output"].address
_OVERTRAVEL = 0x66
_DEVIATION = 0x10


@dataclass
class ModbusFaults:
    """Knobs; ``*_next`` are one-shot counters the next requests consume."""

    delay_s: float = 0.0                 # before every reply (beyond the client's timeout:
                                         # a drive that does not answer)
    exception_next: int = 0              # answer the next requests with this exception...
    exception_code: int = int(ExcCodes.DEVICE_FAILURE)
    ignore_writes_next: int = 0          # acknowledge the next writes but keep nothing
    silent_drives: set[int] = field(default_factory=set)   # these answer 2 s late (after
                                         # the client has given up), and only then act
    unplugged_until: float = 0.0         # monotonic: the cable is out until then
    injected: dict[str, int] = field(default_factory=lambda: {
        "exceptions": 0, "ignored_writes": 0, "alarms": 0, "disconnects": 0, "resets": 0})

    def clear(self) -> None:
        """Back to sound drives (the counts of what was injected stay)."""
        self.delay_s = 0.0
        self.exception_next = self.ignore_writes_next = 0
        self.silent_drives = set()
        self.unplugged_until = 0.0

    @property
    def unplugged(self) -> bool:
        return time.monotonic() < self.unplugged_until


class SimDrive:
    """One AZ-map drive on one simulated axis."""

    def __init__(self, head: SimHead, motor: int) -> None:
        self.head = head
        self.motor = motor
        self.axis: SimAxis = head.axes[motor]
        self.registers = [0] * az.REGISTER_SPACE

    def _put(self, name: str, value: int) -> None:
        a = az.REGISTERS[name].address
        self.registers[a:a + 2] = az.words(value)

    def _get(self, name: str, registers: list[int] | None = None) -> int:
        return az.value_at(registers if registers is not None else self.registers, 0, name)

    def alarm_code(self) -> int:
        axis = self.axis
        if axis.faults.alarm:
            return axis.faults.alarm
        if axis.fatal_following_error:
            return _DEVIATION
        if axis.negative_limit or axis.positive_limit:
            return _OVERTRAVEL
        return 0

    def refresh(self) -> None:
        """The monitors, from the model at the present (call with the head's lock)."""
        self.head.update()
        axis = self.axis
        alarm = self.alarm_code()
        busy = axis.moving or axis.homing
        excited = axis.amp_enabled and not axis.open_loop
        outputs = ((az.OUTPUT_HOME_END if axis.homed else 0)
                   | (az.OUTPUT_READY if excited and not alarm and not busy else 0)
                   | (az.OUTPUT_ALM if alarm else 0)
                   | (az.OUTPUT_BUSY if busy else 0)
                   | (az.OUTPUT_MOVE if axis.moving else 0)
                   | (az.OUTPUT_IN_POS if axis.in_position and not alarm else 0))
        self._put("driver_output", outputs)
        self._put("alarm", alarm)
        self._put("feedback_position", int(axis.reported_counts))
        self._put("feedback_speed", round(axis.velocity_counts_ms * 1e3))

    def write(self, address: int, values: list[int]) -> list[int] | ExcCodes:
        """Act on a write; return what the registers keep (the trigger reads 0 once taken)."""
        if address + len(values) > _READ_ONLY_FROM:
            return ExcCodes.ILLEGAL_ADDRESS
        after = list(self.registers)
        after[address:address + len(values)] = values
        old_in, new_in = self._get("driver_input"), self._get("driver_input", after)
        rising = new_in & ~old_in
        axis = self.axis
        trigger = az.REGISTERS["trigger"].address
        try:
            if rising & az.INPUT_ALM_RST:
                axis.faults.alarm = 0
                if axis.open_loop and not new_in & az.INPUT_FREE:
                    axis.jog_stop()           # excited again (clears a following error)
            # A latched alarm keeps the motor unexcited whatever the inputs say.
            latched = bool(axis.faults.alarm or axis.fatal_following_error)
            if rising & az.INPUT_FREE:
                axis.kill()
            elif old_in & az.INPUT_FREE and not new_in & az.INPUT_FREE and not latched:
                axis.jog_stop()               # excited again, holding where it is
            if rising & az.INPUT_STOP and not latched:
                axis.jog_stop()
            if rising & az.INPUT_ZHOME and not self.alarm_code():
                axis.home(self.motor)
            if (address <= trigger < address + len(values)
                    and self._get("trigger", after) == az.TRIGGER_START):
                if self._start(after):
                    after[trigger:trigger + 2] = [0, 0]
        except SimCommandError:
            return ExcCodes.DEVICE_BUSY       # ZHOME while moving
        self.registers = after
        return after[address:address + len(values)]

    def _start(self, regs: list[int]) -> bool:
        """Take the direct data and start; False where a real drive would not start."""
        axis = self.axis
        if (self.alarm_code() and self.alarm_code() != _OVERTRAVEL) or axis.open_loop:
            return False
        if self._get("driver_input", regs) & (az.INPUT_STOP | az.INPUT_FREE):
            return False
        if self._get("operation_type", regs) != az.OPERATION_ABSOLUTE:
            return False
        speed, accel = self._get("speed", regs), self._get("acceleration", regs)
        if speed <= 0 or accel <= 0:
            return False
        # The model's motion is symmetric: the deceleration rate is not simulated.
        axis.jog_speed = speed / 1e3           # counts/ms
        axis.jog_accel = accel / 1e6           # counts/ms^2
        axis.jog_to(float(self._get("target_position", regs)), self.motor)
        return True


class _NullModem:
    """Two pseudo-terminals joined like a null-modem cable: the server opens one, a
    client the other. Optionally at the line's speed."""

    def __init__(self, baudrate: int, bits_per_byte: int, emulate_line: bool,
                 unplugged: Callable[[], bool] = lambda: False) -> None:
        self.byte_s = bits_per_byte / baudrate if emulate_line else 0.0
        self.unplugged = unplugged
        self._fds: list[int] = []
        self._running = False
        self._thread: threading.Thread | None = None
        self.server_path = self.client_path = ""

    def start(self) -> None:
        ends = []
        for _ in range(2):
            master, slave = os.openpty()
            tty.setraw(slave)      # no echo, no translation, before anyone opens it
            self._fds += [master, slave]
            ends.append((master, os.ttyname(slave)))
        (self._a, self.server_path), (self._b, self.client_path) = ends
        self._running = True
        self._thread = threading.Thread(target=self._run, name="modbus-null-modem",
                                        daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for fd in self._fds:
            try:
                os.close(fd)
            except OSError:
                pass
        self._fds.clear()

    def _run(self) -> None:
        peer = {self._a: self._b, self._b: self._a}
        while self._running:
            try:
                ready, _, _ = select.select(list(peer), [], [], 0.05)
                for fd in ready:
                    data = os.read(fd, 4096)
                    if self.unplugged():
                        continue             # the cable is out: the bytes go nowhere
                    if self.byte_s:
                        time.sleep(len(data) * self.byte_s)
                    os.write(peer[fd], data)
            except OSError:
                time.sleep(0.01)


class ModbusServer:
    """Serve the head's drives on Modbus TCP (``127.0.0.1``) and RTU (a pty) until
    :meth:`stop`."""

    def __init__(self, head: SimHead, *, host: str = "127.0.0.1", tcp_port: int = 0,
                 rtu: bool = True, baudrate: int = 115200, emulate_line: bool = False,
                 link_path: str | None = None, faults: ModbusFaults | None = None) -> None:
        self.head = head
        self.host = host
        self.tcp_port = tcp_port
        self.rtu = rtu
        self.baudrate = baudrate
        self.link_path = link_path
        self.faults = faults or ModbusFaults()
        self.drives = {motor: SimDrive(head, motor) for motor in head.axes}
        self.requests: deque[tuple[int, int, int, int]] = deque(maxlen=1000)
        self.request_count = 0
        # A pty refuses parity settings: the simulated line is 8N1, 10 bits a byte.
        self._modem = (_NullModem(baudrate, 10, emulate_line,
                                  unplugged=lambda: self.faults.unplugged)
                       if rtu else None)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._servers: list[ModbusTcpServer | ModbusSerialServer] = []

    # ---- lifecycle ---------------------------------------------------------------------
    @property
    def tcp_address(self) -> str:
        """``127.0.0.1:PORT``, what a Modbus TCP client connects to."""
        return f"{self.host}:{self.tcp_port}"

    @property
    def rtu_path(self) -> str:
        """The pty a Modbus RTU client opens (the link, if there is one)."""
        if self._modem is None:
            return ""
        return self.link_path or self._modem.client_path

    @property
    def device_ids(self) -> dict[int, str]:
        return {motor: d.axis.spec.name for motor, d in sorted(self.drives.items())}

    def start(self, timeout_s: float = 5.0) -> ModbusServer:
        if self._modem is not None:
            self._modem.start()
            if self.link_path:
                tmp = f"{self.link_path}.new"
                if os.path.lexists(tmp):
                    os.unlink(tmp)
                os.symlink(self._modem.client_path, tmp)
                os.replace(tmp, self.link_path)
        self._thread = threading.Thread(target=self._run, name="modbus-server", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s) or self._error is not None:
            error = self._error or f"not ready after {timeout_s:g} s"
            self.stop()
            raise NotAvailableError(f"the simulated Modbus drives cannot serve on "
                                    f"{self.tcp_address}: {error}")
        return self

    def stop(self) -> None:
        loop = self._loop
        if loop is not None and loop.is_running():
            fut = asyncio.run_coroutine_threadsafe(self._shutdown(), loop)
            try:
                fut.result(timeout=2.0)
            except Exception as err:      # the loop is going away either way
                log.debug("Modbus server shutdown: %s", err)
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._modem is not None:
            self._modem.stop()
        if self.link_path and os.path.islink(self.link_path):
            os.unlink(self.link_path)

    def __enter__(self) -> ModbusServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ---- fault knobs -------------------------------------------------------------------
    def trigger_alarm(self, axis_name: str, code: int) -> None:
        """The drive of ``axis_name`` raises alarm ``code``: its motor stops, not excited."""
        with self.head.lock:
            self.head.update()
            axis = self.head.by_name[axis_name]
            axis.faults.alarm = code
            axis.kill()
            self.faults.injected["alarms"] += 1

    def apply_fault(self, command: FaultCommand) -> dict[str, Any]:
        """Act on one command of :mod:`headd.sim.faults` that drives simulate (MODBUS_COMMANDS);
        what is in force afterwards."""
        name, faults = command.name, self.faults
        refuse_unsimulated(command, MODBUS_COMMANDS, "the Modbus drives",
                           "it acts on the PMAC dialect", "with --modbus")
        if name == "none":
            faults.clear()
        elif name == "disconnect":
            faults.injected["disconnects"] += 1
            faults.unplugged_until = time.monotonic() + float(command.value or 0.0)
        elif name == "reset":
            faults.injected["resets"] += 1
            self.head.reset()
        report: dict[str, Any] = {"active": ["disconnect"] if faults.unplugged else [],
                                  "requests": self.request_count}
        if name == "status":
            report.update(injected=dict(faults.injected), axes=axes_report(self.head))
        return report

    # ---- serving -----------------------------------------------------------------------
    def _run(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        try:
            loop.run_until_complete(self._serve())
        except BaseException as err:          # reported to start()
            self._error = err
            self._ready.set()
        finally:
            loop.close()

    async def _serve(self) -> None:
        self._stopped = asyncio.Event()
        devices = [SimDevice(motor, simdata=SimData(0, count=az.REGISTER_SPACE,
                                                    datatype=DataType.REGISTERS),
                             action=self._action_for(motor))
                   for motor in self.drives]
        tcp = ModbusTcpServer(devices, address=(self.host, self.tcp_port))
        await tcp.serve_forever(background=True)
        self._servers.append(tcp)
        self.tcp_port = tcp.transport.sockets[0].getsockname()[1]
        if self._modem is not None:
            rtu = ModbusSerialServer(devices, framer=FramerType.RTU,
                                     port=self._modem.server_path, baudrate=self.baudrate,
                                     parity="N")
            await rtu.serve_forever(background=True)
            self._servers.append(rtu)
        self._ready.set()
        await self._stopped.wait()

    async def _shutdown(self) -> None:
        for server in self._servers:
            await server.shutdown()
        self._servers.clear()
        self._stopped.set()

    def _action_for(self, motor: int) -> Callable[..., Awaitable[ExcCodes | None]]:
        """The pymodbus hook of one drive: it runs before a request is answered, and may
        rewrite the registers the reply is read from and the values a write keeps."""
        drive = self.drives[motor]

        async def action(function_code: int, start_address: int, address: int, count: int,
                         registers: list[int], set_values: list[int] | list[bool] | None
                         ) -> ExcCodes | None:
            self.requests.append((motor, function_code, address, count))
            self.request_count += 1
            faults = self.faults
            if faults.unplugged:
                # Only TCP gets here (RTU bytes go nowhere): the gateway's answer.
                return ExcCodes.GATEWAY_NO_RESPONSE
            if faults.delay_s:
                await asyncio.sleep(faults.delay_s)
            if motor in faults.silent_drives:
                await asyncio.sleep(2.0)
            if faults.exception_next > 0:
                faults.exception_next -= 1
                faults.injected["exceptions"] += 1
                return ExcCodes(faults.exception_code)
            with self.head.lock:
                if set_values is not None:
                    if faults.ignore_writes_next > 0:
                        faults.ignore_writes_next -= 1
                        faults.injected["ignored_writes"] += 1
                        set_values[:] = drive.registers[address:address + count]
                        return None
                    kept = drive.write(address - start_address, [int(v) for v in set_values])
                    if isinstance(kept, ExcCodes):
                        return kept
                    set_values[:] = kept
                drive.refresh()
                registers[:az.REGISTER_SPACE] = drive.registers
            return None

        return action
