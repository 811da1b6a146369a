"""The Modbus driver against the simulated AZ-map drives: a real pymodbus server on
127.0.0.1 TCP and on a pseudo-terminal (RTU)."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager

import pytest

from headd.drivers import az
from headd.drivers.errors import (
    FaultError,
    HeadTimeoutError,
    LimitError,
    NotAvailableError,
    NotConfiguredError,
    ProtocolError,
)
from headd.drivers.modbus import ModbusController
from headd.drivers.model import KIEL
from headd.sim.modbus_server import ModbusServer
from tests.conftest import free_port

READ, WRITE = 3, 16


def _drive_value(server: ModbusServer, motor: int, name: str) -> int:
    return az.value_at(server.drives[motor].registers, 0, name)


def test_identification_names_the_drives(modbus: ModbusController):
    assert modbus.info is not None and modbus.info.backend == "modbus"
    assert modbus.info.extra["devices"] == {"pan": 1, "tilt": 2, "left_vergence": 3,
                                            "right_vergence": 4}


def test_homing_then_a_multi_axis_move_confirmed_by_read_back(modbus: ModbusController,
                                                              modbus_server: ModbusServer,
                                                              sim_head):
    states = modbus.read_state()
    assert not any(s.homed for s in states.values())
    modbus.activate()
    with pytest.raises(NotConfiguredError, match="not homed"):
        modbus.move({"pan": 1.0})
    modbus.home()
    states = modbus.wait_homed(timeout_s=10.0)
    assert all(s.homed and s.in_position for s in states.values())
    assert sim_head.by_name["pan"].actual == 0.0          # on the home switch, for real

    before = modbus_server.request_count
    modbus.move({"pan": 10.0, "tilt": -5.0, "left_vergence": 4.0, "right_vergence": 3.0})
    requests = list(modbus_server.requests)[-(modbus_server.request_count - before):]
    # Four direct-data writes (to the trigger), then four read-backs of data and status.
    assert requests == ([(m, WRITE, az.DIRECT_DATA[0], az.DIRECT_DATA[1]) for m in (1, 2, 3, 4)]
                        + [(m, READ, az.CONFIRM[0], az.CONFIRM[1]) for m in (1, 2, 3, 4)])
    assert _drive_value(modbus_server, 1, "target_position") == 2000
    assert _drive_value(modbus_server, 1, "trigger") == 0           # taken
    states = modbus.wait_in_position(timeout_s=5.0)
    assert states["pan"].position_deg == pytest.approx(10.0)
    assert states["tilt"].position_deg == pytest.approx(-5.0)
    assert states["left_vergence"].position_deg == pytest.approx(4.0, abs=0.006)
    assert states["right_vergence"].position_deg == pytest.approx(3.0, abs=0.006)
    assert sim_head.by_name["tilt"].actual == -1000.0


def test_rtu_through_a_pyserial_url(modbus_server: ModbusServer, tmp_path):
    """RTU on the pty, opened as ``spy://`` so the traffic dump shows the frames."""
    dump = tmp_path / "rtu.txt"
    ctl = ModbusController(KIEL, port=f"spy://{modbus_server.rtu_path}?file={dump}",
                           transport="rtu", parity="N", timeout_s=0.5, retries=0)
    ctl.open()
    try:
        ctl.activate()
        ctl.home(["pan"])
        ctl.wait_homed(["pan"], timeout_s=10.0)
        ctl.move({"pan": -2.5})
        assert ctl.wait_in_position(["pan"], timeout_s=5.0)["pan"].position_deg == -2.5
    finally:
        ctl.close()
    # Device 1, read holding registers from 0x007C: the first request of every state read.
    assert "01 03 00 7c 00 06" in dump.read_text().lower()


def test_speed_and_acceleration_ride_with_the_next_move(homed_modbus: ModbusController,
                                                        modbus_server: ModbusServer):
    homed_modbus.set_speed({"pan": 45.0})
    homed_modbus.set_acceleration({"pan": 90.0})
    homed_modbus.move({"pan": 5.0})
    assert _drive_value(modbus_server, 1, "speed") == 9000           # 45 deg/s x 200
    assert _drive_value(modbus_server, 1, "acceleration") == 18000
    with pytest.raises(LimitError, match="outside"):
        homed_modbus.set_speed({"pan": 1000.0})


def test_soft_limits_refuse_before_anything_is_sent(homed_modbus: ModbusController,
                                                    modbus_server: ModbusServer):
    before = modbus_server.request_count
    with pytest.raises(LimitError) as err:
        homed_modbus.move({"tilt": 1.0, "pan": 95.0})
    assert str(err.value) == "pan 95 deg is outside its soft limits [-90, 90] deg"
    assert modbus_server.request_count == before


def test_a_write_the_drive_ignores_is_caught_and_the_axes_stopped(homed_modbus: ModbusController,
                                                                  modbus_server: ModbusServer,
                                                                  sim_head):
    modbus_server.faults.ignore_writes_next = 1           # the first axis's move is lost
    with pytest.raises(ProtocolError, match=r"drive 1 \(pan\) ignored the move to 20.0000"):
        homed_modbus.move({"pan": 20.0, "tilt": 20.0})
    states = homed_modbus.wait_in_position(timeout_s=5.0)
    assert states["pan"].position_deg == 0.0
    # Tilt had started: it was stopped, well short of its target.
    assert states["tilt"].position_deg < 5.0
    assert not sim_head.by_name["tilt"].moving


def test_a_drive_that_keeps_the_data_but_not_the_trigger_is_an_error(
        homed_modbus: ModbusController, modbus_server: ModbusServer, sim_head):
    """Tilt's STOP input is held by another master (a PLC): its drive keeps the direct
    data but does not start. The trigger still reads 1: an error, and pan, which did
    start, is stopped."""
    from pymodbus.client import ModbusTcpClient

    host, port = modbus_server.tcp_address.rsplit(":", 1)
    plc = ModbusTcpClient(host, port=int(port), timeout=2.0)
    assert plc.connect()
    try:
        held = plc.write_registers(az.REGISTERS["driver_input"].address,
                                   az.words(az.INPUT_STOP), device_id=2)
        assert not held.isError()
    finally:
        plc.close()
    with pytest.raises(ProtocolError, match=r"drive 2 \(tilt\) ignored the move to 20.0000 deg "
                       r"\(reads back target 4000 steps, trigger 1\)"):
        homed_modbus.move({"pan": 20.0, "tilt": 20.0})
    assert _drive_value(modbus_server, 2, "target_position") == 4000      # data kept
    time.sleep(0.3)
    assert moving(sim_head) == []
    assert sim_head.by_name["pan"].actual < 5.0 * 200                   # not 20 deg
    assert sim_head.by_name["tilt"].actual == 0.0


def test_an_alarm_is_a_fault_until_reset(homed_modbus: ModbusController,
                                         modbus_server: ModbusServer, sim_head):
    modbus_server.trigger_alarm("tilt", 0x30)
    state = homed_modbus.read_state()["tilt"]
    assert state.fault and not state.enabled
    assert state.fault_reason == "alarm 0x30 overload"
    with pytest.raises(FaultError, match="drive 2 \\(tilt\\) did not move .*0x30 overload") as err:
        homed_modbus.move({"tilt": 3.0})
    assert err.value.code == 0x30 and err.value.axis == "tilt"
    with pytest.raises(FaultError, match="tilt failed: alarm 0x30"):
        homed_modbus.wait_in_position(["tilt"], timeout_s=1.0)
    homed_modbus.stop(["tilt"])               # no way round the alarm
    assert sim_head.by_name["tilt"].open_loop
    assert homed_modbus.read_state()["tilt"].fault
    homed_modbus.reset_alarms(["tilt"])
    state = homed_modbus.read_state()["tilt"]
    assert not state.fault and state.enabled
    homed_modbus.move({"tilt": 3.0})
    assert homed_modbus.wait_in_position(["tilt"], timeout_s=5.0)["tilt"].position_deg == 3.0


def test_kill_frees_the_motor_and_stop_excites_it(homed_modbus: ModbusController, sim_head):
    homed_modbus.kill(["pan"])
    assert not homed_modbus.read_state()["pan"].enabled
    assert sim_head.by_name["pan"].open_loop
    with pytest.raises(FaultError, match="free"):
        homed_modbus.move({"pan": 2.0})
    homed_modbus.stop(["pan"])
    assert homed_modbus.read_state()["pan"].enabled
    homed_modbus.move({"pan": 2.0})
    assert homed_modbus.wait_in_position(["pan"], timeout_s=5.0)["pan"].position_deg == 2.0


@pytest.mark.parametrize("code,cls,words", [(2, ProtocolError, "illegal data address"),
                                            (4, FaultError, "device failure")])
def test_exception_responses_become_errors(modbus: ModbusController,
                                           modbus_server: ModbusServer, code, cls, words):
    modbus_server.faults.exception_code = code
    modbus_server.faults.exception_next = 1
    with pytest.raises(cls, match=f"drive 1 \\(pan\\) refused .*exception {code} \\({words}\\)") \
            as err:
        modbus.read_state()
    assert err.value.code == code and err.value.raw == bytes([1, 0x83, code])
    assert modbus.read_state()["pan"].position_deg == 0.0      # the next one is answered


def test_a_drive_that_does_not_answer_times_out(modbus: ModbusController,
                                                modbus_server: ModbusServer):
    modbus_server.faults.delay_s = 1.0
    t0 = time.monotonic()
    with pytest.raises(HeadTimeoutError, match=r"drive 1 \(pan\) did not answer .* 0.5 s"):
        modbus.read_state()
    assert time.monotonic() - t0 < 1.0         # bounded by the timeout, not the drive
    modbus_server.faults.delay_s = 0.0
    time.sleep(0.6)                            # the late reply arrives and is dropped
    assert set(modbus.read_state()) == set(KIEL.axes)


ALL_AXES = ("pan", "tilt", "left_vergence", "right_vergence")


@contextmanager
def silent_drive(server: ModbusServer, motor: int, drain_s: float) -> Iterator[None]:
    """Drive ``motor`` answers too late while inside; its late replies drain after."""
    server.faults.silent_drives = {motor}
    try:
        yield
    finally:
        server.faults.silent_drives = set()
        time.sleep(drain_s)


def start_slow_moves(ctl: ModbusController) -> None:
    ctl.set_speed({n: 2.0 for n in ALL_AXES})
    ctl.move({n: 20.0 for n in ALL_AXES})
    time.sleep(0.3)


def moving(sim_head, names=ALL_AXES) -> list[str]:
    with sim_head.lock:
        sim_head.update()
        return [n for n in names if sim_head.by_name[n].moving]


def test_one_silent_drive_does_not_keep_stop_from_the_others(homed_modbus: ModbusController,
                                                             modbus_server: ModbusServer,
                                                             sim_head):
    start_slow_moves(homed_modbus)
    with silent_drive(modbus_server, 1, drain_s=2.2):    # pan's drive stops answering
        with pytest.raises(HeadTimeoutError, match=r"drive 1 \(pan\)"):
            homed_modbus.stop()
        time.sleep(0.3)
        assert moving(sim_head, ALL_AXES[1:]) == []


def test_close_stops_every_axis_it_can_when_the_state_cannot_be_read(
        homed_modbus: ModbusController, modbus_server: ModbusServer, sim_head):
    start_slow_moves(homed_modbus)
    with silent_drive(modbus_server, 1, drain_s=2.2):    # the state read fails at pan
        homed_modbus.close()
        time.sleep(0.3)
        assert moving(sim_head, ALL_AXES[1:]) == []


def test_a_move_whose_reply_is_lost_is_stopped_too(homed_modbus: ModbusController,
                                                   modbus_server: ModbusServer, sim_head):
    homed_modbus.set_speed({n: 2.0 for n in ALL_AXES})
    with silent_drive(modbus_server, 3, drain_s=0.5):    # takes the move, answers too late
        with pytest.raises(HeadTimeoutError, match="left_vergence"):
            homed_modbus.move({n: 20.0 for n in ALL_AXES})
        time.sleep(2.5)                                  # its move, then its STOP, land
        assert moving(sim_head) == []


def test_nothing_listening_on_the_tcp_port():
    ctl = ModbusController(KIEL, port=f"127.0.0.1:{free_port()}", transport="tcp",
                           timeout_s=0.3, retries=0)
    with pytest.raises(NotAvailableError, match="cannot connect to Modbus TCP 127.0.0.1:"):
        ctl.open()
    assert not ctl.is_open


def test_silent_serial_line_times_out_at_open(silent_pty):
    ctl = ModbusController(KIEL, port=silent_pty, transport="rtu", parity="N", timeout_s=0.2,
                           retries=0)
    with pytest.raises(HeadTimeoutError, match=f"no drive answered on Modbus RTU {silent_pty}"):
        ctl.open()
    assert not ctl.is_open


def test_parity_a_pty_cannot_take_is_named(modbus_server: ModbusServer):
    ctl = ModbusController(KIEL, port=modbus_server.rtu_path, transport="rtu", parity="E")
    with pytest.raises(NotAvailableError, match="a pseudo-terminal takes parity N only"):
        ctl.open()


def test_retries_are_counted_in_the_timeout(modbus_server: ModbusServer):
    ctl = ModbusController(KIEL, port=modbus_server.tcp_address, transport="tcp",
                           timeout_s=0.2, retries=1)
    ctl.open()
    try:
        modbus_server.faults.delay_s = 0.6
        before = modbus_server.request_count
        with pytest.raises(HeadTimeoutError, match="within 0.2 s, 2 tries"):
            ctl.read_state()
        assert modbus_server.request_count - before == 2       # sent twice, no more
    finally:
        modbus_server.faults.delay_s = 0.0
        time.sleep(0.7)
        ctl.close()


def test_bad_ports_are_named():
    with pytest.raises(NotConfiguredError, match="not host:port"):
        ModbusController(KIEL, port="localhost", transport="tcp")
    with pytest.raises(NotAvailableError, match="/dev/ttyNOPE: no such device"):
        ModbusController(KIEL, port="/dev/ttyNOPE", transport="rtu").open()


def test_a_lost_tcp_link_is_an_error_and_reconnect_takes_it_back(sim_head):
    server = ModbusServer(sim_head, rtu=False).start()
    port = server.tcp_port
    ctl = ModbusController(KIEL, port=server.tcp_address, transport="tcp", timeout_s=0.3,
                           retries=0)
    ctl.open()
    try:
        server.stop()                              # the drive's network goes away
        t0 = time.monotonic()
        with pytest.raises(NotAvailableError, match=f"Modbus TCP 127.0.0.1:{port} lost"):
            ctl.read_state()
        assert time.monotonic() - t0 < 2.0
        server = ModbusServer(sim_head, rtu=False, tcp_port=port).start()
        ctl.reconnect()
        assert set(ctl.read_state()) == set(KIEL.axes)
    finally:
        ctl.close()
        server.stop()
