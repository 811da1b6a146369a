"""``headd sim`` (the simulated controller, and the simulated Modbus drives, for any
client; fault commands on stdin) and ``headd probe``, run as a user would."""

from __future__ import annotations

import json
import select
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager

import pytest
import serial

from headd.drivers.model import AXIS_NAMES
from tests.conftest import ROOT, altered_dialect, altered_dialect_text, headd, raw_reply


def _check_probe_output(text: str, *keys: str) -> dict:
    out = json.loads(text)
    assert set(out) == {"controller", "axes", *keys}
    assert set(out["axes"]) == set(AXIS_NAMES)
    for state in out["axes"].values():
        assert isinstance(state["position_deg"], float)
        assert isinstance(state["in_position"], bool) and isinstance(state["homed"], bool)
    return out


def test_probe_on_the_built_in_simulator():
    result = headd("probe")
    assert result.returncode == 0, result.stderr
    out = _check_probe_output(result.stdout)
    assert out["controller"]["backend"] == "sim"


def test_probe_with_cameras_grabs_a_pair_and_shows_what_the_cameras_kept():
    result = headd("probe", "--cameras")
    assert result.returncode == 0, result.stderr
    cameras = _check_probe_output(result.stdout, "cameras")["cameras"]
    assert cameras == {"backend": "sim", "pairs": 1, "dropped": 0, "skew_s": 0.0,
                       "max_skew_s": 0.04, "controls": None}


def test_probe_over_the_pty(pmac_server, tmp_path):
    cfg = tmp_path / "trc.toml"
    cfg.write_text(f'[motion]\nbackend = "trc"\nport = "{pmac_server.port}"\n')
    result = headd("probe", "--config", str(cfg))
    assert result.returncode == 0, result.stderr
    out = _check_probe_output(result.stdout)
    assert out["controller"]["model"].startswith("PMAC1")


def test_probe_of_a_silent_controller_fails_in_one_line(silent_pty, tmp_path):
    cfg = tmp_path / "trc.toml"
    cfg.write_text(f'[motion]\nbackend = "trc"\nport = "{silent_pty}"\ntimeout_s = 0.3\n'
                   'retries = 0\n')
    t0 = time.monotonic()
    result = headd("probe", "--config", str(cfg))
    assert result.returncode == 1
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "no controller answered" in lines[0] and silent_pty in lines[0]
    assert time.monotonic() - t0 < 10.0        # interpreter start-up included


@contextmanager
def _headd_sim(*args: str, stdin: int = subprocess.DEVNULL
               ) -> Iterator[tuple[dict, subprocess.Popen[str]]]:
    """``headd sim ARGS`` in a subprocess; yields the JSON line it prints first and the
    process, and on leaving asserts that SIGTERM stops it cleanly. Its stdin is empty
    unless ``stdin=subprocess.PIPE``."""
    proc = subprocess.Popen([sys.executable, "-m", "headd", "sim", *args], stdin=stdin,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        yield json.loads(proc.stdout.readline()), proc
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=5) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_headd_sim_speaks_the_dialect_to_any_serial_client():
    with _headd_sim() as (info, _):
        assert info["serial"].startswith("/dev/pts/")
        with serial.Serial(info["serial"], 115200, timeout=0.05) as port:
            reply = raw_reply(port, b"#1P")
            assert reply.endswith(b"\r\x06") and float(reply[:-2]) == 0.0
            assert raw_reply(port, b"#1J=1000") == b"\x06"
            deadline = time.monotonic() + 5.0
            while float(raw_reply(port, b"#1P")[:-2]) != 1000.0:
                assert time.monotonic() < deadline, "#1P never reached 1000"
                time.sleep(0.02)
            assert raw_reply(port, b"HELLO") == b"\x07ERR003\r"


def test_headd_sim_serves_the_dialect_it_is_given(tmp_path):
    lab = tmp_path / "lab.toml"
    lab.write_text(altered_dialect_text(), encoding="utf-8")
    dialect = altered_dialect()
    with _headd_sim("--dialect", str(lab)) as (info, _):
        assert info["dialect"] == str(lab)
        with serial.Serial(info["serial"], 115200, timeout=0.05) as port:
            assert raw_reply(port, b"#1JS=2.5", dialect) == b"\x06"
            assert raw_reply(port, b"#1JS", dialect) == b"2.5\r\x06"
            assert raw_reply(port, b"#1KILL", dialect) == b"\x06"
            assert raw_reply(port, b"#1K", dialect) == b"\x02ERROR 003\r"


def test_headd_sim_refuses_a_bad_dialect_in_one_line_naming_the_key(tmp_path):
    lab = tmp_path / "lab.toml"
    lab.write_text(altered_dialect_text().replace('kill = "KILL"', 'kill = "HM"'),
                   encoding="utf-8")
    result = headd("sim", "--dialect", str(lab))
    assert result.returncode == 2 and result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and f"{lab}: commands.kill: ambiguous" in lines[0]


def _fault(proc: subprocess.Popen[str], line: str) -> dict:
    """Send ``headd sim`` one fault command on its stdin; its one-line JSON answer."""
    assert proc.stdin is not None and proc.stdout is not None
    proc.stdin.write(line + "\n")
    proc.stdin.flush()
    ready, _, _ = select.select([proc.stdout], [], [], 5.0)
    assert ready, f"no answer to {line!r} within 5 s"
    return json.loads(proc.stdout.readline())


def test_headd_sim_takes_fault_commands_on_stdin_and_serves_on_after_its_end():
    with _headd_sim(stdin=subprocess.PIPE) as (info, proc):
        with serial.Serial(info["serial"], 115200, timeout=0.05) as port:
            assert _fault(proc, "err 13") == {"ok": True, "fault": "err 13",
                                              "active": ["err 13"], "lines": 0,
                                              "connected": True}
            assert raw_reply(port, b"#1P") == b"\x07ERR013\r"
            answer = _fault(proc, "err")
            assert answer["ok"] is False and "err takes one argument, CODE" in answer["error"]
            assert _fault(proc, "beyond")["active"] == ["err 13", "beyond"]
            assert _fault(proc, "none")["active"] == []
            assert raw_reply(port, b"#1P") == b"0\r\x06"
            proc.stdin.close()                          # the end of the commands...
            time.sleep(0.3)
            assert proc.poll() is None                  # ...is not the end of the simulator
            assert raw_reply(port, b"#2P") == b"0\r\x06"


def test_headd_sim_modbus_says_which_fault_commands_apply():
    with _headd_sim("--modbus", stdin=subprocess.PIPE) as (_, proc):
        answer = _fault(proc, "stale")
        assert answer["ok"] is False
        assert "not simulated by the Modbus drives" in answer["error"]
        assert "disconnect SECONDS, reset, none, status" in answer["error"]
        assert _fault(proc, "reset") == {"ok": True, "fault": "reset", "active": [],
                                         "requests": 0}


def test_headd_sim_help_lists_the_fault_commands():
    result = headd("sim", "--help")
    assert result.returncode == 0
    for command in ("err CODE", "beyond", "stale", "drop P", "corrupt P", "silent",
                    "disconnect SECONDS", "reset", "none", "status"):
        assert f"\n  {command} " in result.stdout
    assert "With --modbus only disconnect, reset, none, status apply" in result.stdout


# ---- Modbus drives -------------------------------------------------------------------------
def _wait_in_position(client, device_id: int, deadline_s: float = 5.0) -> None:
    from headd.drivers import az
    deadline = time.monotonic() + deadline_s
    while True:
        regs = client.read_holding_registers(az.STATUS[0], count=az.STATUS[1],
                                             device_id=device_id).registers
        if az.value_at(regs, az.STATUS[0], "driver_output") & az.OUTPUT_IN_POS:
            return
        assert time.monotonic() < deadline, "IN-POS never set"
        time.sleep(0.02)


def _absolute_move(client, device_id: int, steps: int) -> None:
    from headd.drivers import az
    client.write_registers(az.DIRECT_DATA[0], az.block(*az.DIRECT_DATA, {
        "operation_type": az.OPERATION_ABSOLUTE, "target_position": steps, "speed": 20000,
        "acceleration": 100000, "deceleration": 100000, "current": 1000, "trigger": 1}),
        device_id=device_id)


def test_headd_sim_modbus_serves_any_modbus_client():
    """Done-when 1: feedback position at 0x00CC, an absolute direct-data move, the new
    position read back once IN-POS is set; on TCP and on the RTU pty."""
    from pymodbus import FramerType
    from pymodbus.client import ModbusSerialClient, ModbusTcpClient

    with _headd_sim("--modbus") as (info, _):
        host, port = info["modbus_tcp"].split(":")
        assert host == "127.0.0.1" and int(port) > 0
        assert info["modbus_rtu"].startswith("/dev/pts/")
        assert info["devices"] == {"1": "pan", "2": "tilt", "3": "left_vergence",
                                   "4": "right_vergence"}
        clients = [(ModbusTcpClient(host, port=int(port), timeout=2.0), 1, 1000),
                   (ModbusSerialClient(info["modbus_rtu"], framer=FramerType.RTU,
                                       baudrate=info["baudrate"], parity=info["parity"],
                                       timeout=2.0), 2, -600)]
        for client, device, steps in clients:
            assert client.connect()
            try:
                position = client.read_holding_registers(0x00CC, count=2, device_id=device)
                assert not position.isError() and position.registers == [0, 0]
                _absolute_move(client, device, steps)
                _wait_in_position(client, device)
                regs = client.read_holding_registers(0x00CC, count=2, device_id=device)
                assert client.convert_from_registers(
                    regs.registers, client.DATATYPE.INT32) == steps
            finally:
                client.close()


@pytest.mark.parametrize("transport", ["tcp", "rtu"])
def test_probe_over_modbus(modbus_server, tmp_path, transport):
    """Done-when 2: a Modbus config pointed at the simulator prints the four axes."""
    port = modbus_server.tcp_address if transport == "tcp" else modbus_server.rtu_path
    cfg = tmp_path / "modbus.toml"
    cfg.write_text(f'[motion]\nbackend = "modbus"\ntransport = "{transport}"\nport = "{port}"\n'
                   'parity = "N"\n')
    result = headd("probe", "--config", str(cfg))
    assert result.returncode == 0, result.stderr
    out = _check_probe_output(result.stdout)
    assert out["controller"]["backend"] == "modbus"
    assert out["controller"]["extra"]["devices"]["left_vergence"] == 3


def test_probe_of_a_dead_modbus_port_fails_in_one_line(tmp_path):
    from tests.conftest import free_port
    cfg = tmp_path / "modbus.toml"
    address = f"127.0.0.1:{free_port()}"
    cfg.write_text(f'[motion]\nbackend = "modbus"\ntransport = "tcp"\nport = "{address}"\n'
                   'timeout_s = 0.3\nretries = 0\n')
    t0 = time.monotonic()
    result = headd("probe", "--config", str(cfg))
    assert result.returncode == 1 and result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and f"cannot connect to Modbus TCP {address}" in lines[0]
    assert time.monotonic() - t0 < 10.0        # interpreter start-up included


def test_probe_of_silent_modbus_drives_fails_in_one_line(silent_pty, tmp_path):
    cfg = tmp_path / "modbus.toml"
    cfg.write_text(f'[motion]\nbackend = "modbus"\nport = "{silent_pty}"\nparity = "N"\n'
                   'timeout_s = 0.3\nretries = 0\n')
    result = headd("probe", "--config", str(cfg))
    assert result.returncode == 1 and result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and f"no drive answered on Modbus RTU {silent_pty}" in lines[0]


def test_headd_sim_modbus_on_a_port_in_use_fails_in_one_line():
    import socket
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        result = headd("sim", "--modbus", "--modbus-port", str(port))
    assert result.returncode == 1 and result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and f"cannot serve on 127.0.0.1:{port}" in lines[0], lines


def test_headd_sim_serves_the_unit_asked_for():
    with _headd_sim("--unit", "4") as (info, _):
        assert info["unit"] == 4 and info["serial"].startswith("/dev/pts/")


def test_headd_sim_truth_prints_the_unit_of_the_option_or_the_config(tmp_path):
    from headd.cli.sim import unit_truth
    from headd.drivers.model import KIEL

    result = headd("sim", "truth", "--unit", "4")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout) == unit_truth(KIEL, 4, 25.0)
    config = tmp_path / "unit.toml"
    config.write_text("[sim]\nunit = 5\n\n[cameras]\nfps = 60\n")
    result = headd("sim", "truth", "--config", str(config))
    assert json.loads(result.stdout) == unit_truth(KIEL, 5, 60.0)
    result = headd("sim", "truth", "--config", str(config), "--unit", "0")
    assert json.loads(result.stdout)["left"]["dist"] == [0.0] * 5


@pytest.mark.parametrize(("args", "why"), [
    (("sim", "truth", "--unit", "-1"), "argument --unit: -1: allowed is 0-1000000"),
    (("run", "--unit", "x"), "argument --unit: 'x' is not a whole number"),
    (("explore", "--scene", "lab", "--unit", "1.5"), "argument --unit: '1.5' is not a whole"),
    (("bench", "loop", "--unit", "-3"), "argument --unit: -3: allowed is 0-1000000"),
])
def test_a_bad_unit_is_one_line_naming_it(args, why):
    result = headd(*args)
    assert result.returncode == 2
    assert why in result.stderr and "Traceback" not in result.stderr


def test_a_bad_sim_unit_in_the_config_is_one_line_naming_the_key(tmp_path):
    config = tmp_path / "bad.toml"
    config.write_text("[sim]\nunit = -2\n")
    result = headd("sim", "truth", "--config", str(config))
    assert result.returncode != 0 and "sim.unit" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
