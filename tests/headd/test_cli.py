"""The command line, run as a user would: ``python -m headd`` in a subprocess."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from typing import Any
from contextlib import contextmanager

import pytest
import serial

from headd.drivers.model import AXIS_NAMES

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def headd(*args: str, timeout: float = 30.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "headd", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


def _check_probe_output(text: str) -> dict:
    out = json.loads(text)
    assert set(out) == {"controller", "axes"}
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


def test_config_check_and_show(tmp_path):
    good = tmp_path / "good.toml"
    good.write_text('[head]\nname = "lab"\n')
    result = headd("config", "check", str(good))
    assert result.returncode == 0 and "ok" in result.stdout
    bad = tmp_path / "bad.toml"
    bad.write_text('[motion]\nbaudrate = 1200\n')
    result = headd("config", "check", str(bad))
    assert result.returncode == 2
    assert "motion.baudrate = 1200" in result.stderr and "115200" in result.stderr
    result = headd("config", "show", "--config", str(good))
    assert result.returncode == 0 and 'name = "lab"' in result.stdout


def test_config_doc_prints_the_committed_reference():
    result = headd("config", "doc")
    assert result.returncode == 0 and result.stderr == ""
    with open(os.path.join(ROOT, "docs", "config.md"), encoding="utf-8") as f:
        assert result.stdout == f.read()
    assert "| `stall_limit_s` | number | `3.0` | a number in [0.25, 60] |" in result.stdout


def _limit_memory() -> None:
    import resource
    # Should the file be read whole after all (/dev/zero), fail soon, not take the machine.
    resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))


@pytest.mark.parametrize("kind", ["fifo", "/dev/zero", "directory", "non-utf-8", "nested"])
def test_config_check_of_what_is_no_config_file_is_one_line_and_never_hangs(kind, tmp_path):
    path = tmp_path / "head.toml"
    if kind == "fifo":
        os.mkfifo(path)                       # nobody ever writes to it
    elif kind == "directory":
        path.mkdir()
    elif kind == "non-utf-8":
        path.write_bytes(b'[head]\nname = "\xff"\n')
    elif kind == "nested":
        path.write_text("a = " + "[" * 5000 + "]" * 5000)
    else:
        path = kind
    try:
        result = subprocess.run([sys.executable, "-m", "headd", "config", "check", str(path)],
                                capture_output=True, text=True, timeout=20, cwd=ROOT,
                                preexec_fn=_limit_memory)
    except subprocess.TimeoutExpired:
        pytest.fail(f"config check of a {kind} did not end")
    assert result.returncode == 2 and result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"headd config check: {path}: "), lines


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


def _raw_reply(port: serial.Serial, line: bytes) -> bytes:
    port.reset_input_buffer()
    port.write(line + b"\r")
    buf = b""
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        buf += port.read(port.in_waiting or 1)
        if buf.endswith(b"\x06") or (b"\x07" in buf and buf.endswith(b"\r")):
            return buf
    raise AssertionError(f"no reply to {line!r}: {buf!r}")


def test_headd_sim_speaks_the_dialect_to_any_serial_client():
    with _headd_sim() as (info, _):
        assert info["serial"].startswith("/dev/pts/")
        with serial.Serial(info["serial"], 115200, timeout=0.05) as port:
            reply = _raw_reply(port, b"#1P")
            assert reply.endswith(b"\r\x06") and float(reply[:-2]) == 0.0
            assert _raw_reply(port, b"#1J=1000") == b"\x06"
            deadline = time.monotonic() + 5.0
            while float(_raw_reply(port, b"#1P")[:-2]) != 1000.0:
                assert time.monotonic() < deadline, "#1P never reached 1000"
                time.sleep(0.02)
            assert _raw_reply(port, b"HELLO") == b"\x07ERR003\r"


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
            assert _raw_reply(port, b"#1P") == b"\x07ERR013\r"
            answer = _fault(proc, "err")
            assert answer["ok"] is False and "err takes one argument, CODE" in answer["error"]
            assert _fault(proc, "beyond")["active"] == ["err 13", "beyond"]
            assert _fault(proc, "none")["active"] == []
            assert _raw_reply(port, b"#1P") == b"0\r\x06"
            proc.stdin.close()                          # the end of the commands...
            time.sleep(0.3)
            assert proc.poll() is None                  # ...is not the end of the simulator
            assert _raw_reply(port, b"#2P") == b"0\r\x06"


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


def test_bench_serial_reports_rate_beside_the_line_limit():
    result = headd("bench", "serial", "--seconds", "0.5", "--baud", "115200")
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    (row,) = out["results"]
    assert row["baudrate"] == 115200 and row["reads"] > 0
    assert row["request_bytes"] == 37.0        # 36 characters and CR, one line
    assert 0 < row["fraction_of_line_limit"] <= 1.05


def test_vision_writes_the_figures_for_an_image_pair(tmp_path):
    import cv2

    from headd.vision.synthetic import shifted_pair, to_uint8

    left, right = (to_uint8(x) for x in shifted_pair(6.0, seed=2))
    cv2.imwrite(str(tmp_path / "left.png"), left)
    cv2.imwrite(str(tmp_path / "right.png"), right)
    out = tmp_path / "figures"
    result = headd("vision", str(tmp_path / "left.png"), str(tmp_path / "right.png"),
                   "--out", str(out))
    assert result.returncode == 0, result.stderr
    files = json.loads(result.stdout)["files"]
    for level in range(6):
        for kind in ("magnitude", "phase", "confidence", "disparity", "scanline"):
            assert f"level{level}_{kind}.png" in files
    overview = cv2.imread(str(out / "overview.png"))
    assert overview is not None and overview.shape == (6 * 240, 5 * 256, 3)
    dense = cv2.imread(str(out / "dense_disparity.png"))
    assert dense.shape[:2] == (480, 512) and dense.any()


def test_vision_says_what_is_wrong_with_its_input(tmp_path):
    result = headd("vision", str(tmp_path / "nope.png"), str(tmp_path / "nope.png"),
                   "--out", str(tmp_path))
    assert result.returncode == 2 and "cannot read image" in result.stderr
    result = headd("vision", "--out", str(tmp_path))
    assert result.returncode == 2 and "LEFT and RIGHT" in result.stderr


def test_bench_vision_reports_every_figure_beside_opencv():
    result = headd("bench", "vision", "--repeats", "2", timeout=120)
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert set(out["center_disparity_ms"]) == {str(level) for level in range(6)}
    assert out["ratios"]["disparity_map_over_stereo_bm"] == pytest.approx(
        out["disparity_map_ms"] / out["stereo_bm_ms"], rel=0.01)
    # the pair has a known disparity: each method's error is reported beside its speed
    assert out["accuracy"]["disparity_map"]["rms_px"] < 0.2
    assert set(out["accuracy"]) == {"disparity_map", "stereo_bm", "stereo_sgbm"}


def test_explore_json_lists_points_with_truth(tmp_path):
    plot = tmp_path / "polar.png"
    result = headd("explore", "--scene", "lab", "--azimuth", "-20:10", "--json",
                   "--plot", str(plot), timeout=300)
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert out["points"], out["outcome"]
    for p in out["points"]:
        assert isinstance(p["azimuth_deg"], float) and isinstance(p["elevation_deg"], float)
        assert isinstance(p["z_mm"], float) and isinstance(p["z_true_mm"], float)
        assert isinstance(p["cycles"], int) and p["cycles"] > 0
        assert -21 <= p["azimuth_deg"] <= 11
    import cv2
    assert cv2.imread(str(plot)) is not None


def test_explore_prints_a_table_and_takes_a_leading_minus_range(tmp_path):
    result = headd("explore", "--scene", "plane", "--azimuth", "-5:5", "--plot", "none",
                   timeout=300)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    assert lines[0].split()[:3] == ["azimuth", "elev", "Z"]
    assert "explored:" in lines[-1]


def test_explore_of_nothing_says_so_and_fails():
    result = headd("explore", "--scene", "blank", "--azimuth", "-10:10", "--plot", "none",
                   timeout=300)
    assert result.returncode == 1
    assert "nothing measurable" in result.stdout


def test_step_response_json(tmp_path):
    result = headd("experiment", "step-response", "--json", "--cycles", "12",
                   "--plot", str(tmp_path / "s.png"), timeout=300)
    assert result.returncode == 0, result.stderr
    runs = json.loads(result.stdout)["runs"]
    assert {(r["preset"], r["noise"]) for r in runs} == {("paper", 0.0), ("paper", 0.33),
                                                         ("fast", 0.0), ("fast", 0.33)}
    for r in runs:
        assert r["cycles_to_half_px"] is None or isinstance(r["cycles_to_half_px"], int)
        assert r["seconds_to_half_px"] is None or isinstance(r["seconds_to_half_px"], float)
    fast = next(r for r in runs if r["preset"] == "fast" and r["noise"] == 0.0)
    assert fast["seconds_to_half_px"] == pytest.approx(fast["cycles_to_half_px"] * 0.04)


def test_bench_loop_reports_both_rates():
    result = headd("bench", "loop", "--cycles", "16", timeout=300)
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert out["cycles_per_s_rendering_excluded"] > out["cycles_per_s_rendering_included"] > 0
    assert set(out["ms_per_cycle_by_level_rendering_excluded"]) == {"0", "1", "2", "3", "4"}


def test_run_once_explores_and_prints_the_depth_table(tmp_path):
    from tests.conftest import free_port
    cfg = tmp_path / "small.toml"
    cfg.write_text(f'[zenoh]\nlisten = ["tcp/127.0.0.1:{free_port()}"]\n'
                   '[daemon]\nazimuth = [-16.0, -6.0]\n')
    result = headd("run", "--once", "--config", str(cfg), timeout=240)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    assert lines[0].split()[:3] == ["azimuth", "elev", "Z"]
    rows = [line for line in lines[1:-1] if line.strip()]
    assert rows and all(-17 <= float(r.split()[0]) <= -5 for r in rows)
    assert "explored:" in lines[-1]


def test_a_client_without_a_daemon_fails_in_one_line():
    from tests.conftest import free_port
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    result = headd("status", "--connect", endpoint, timeout=60)
    assert result.returncode == 1 and result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and f"cannot reach the daemon at {endpoint}" in lines[0]


def test_every_message_schema_is_documented():
    from headd.bus import messages
    doc = open(os.path.join(ROOT, "docs", "messages.md")).read()
    schemas = [v for k, v in vars(messages).items() if k.startswith("SCHEMA_")]
    assert schemas
    for schema in schemas:
        assert f"## {schema}" in doc, schema


def test_fixate_refuses_a_non_finite_direction_before_connecting():
    result = headd("fixate", "nan", "0", "--connect", "tcp/127.0.0.1:1")
    assert result.returncode == 2 and "not a finite number" in result.stderr


# ---- Modbus drives and the example configs ---------------------------------------------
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


@pytest.mark.parametrize("name,words", [
    ("kiel-trc.toml", "model kiel, motion backend trc, cameras v4l2"),
    ("modbus-az.toml", "model humanoid, motion backend modbus, cameras v4l2")])
def test_example_configs_pass_config_check(name, words):
    path = os.path.join(ROOT, "configs", name)
    result = headd("config", "check", path)
    assert result.returncode == 0, result.stderr
    assert words in result.stdout


def test_every_example_config_is_checked_here():
    names = {"kiel-trc.toml", "modbus-az.toml"}
    assert set(os.listdir(os.path.join(ROOT, "configs"))) == names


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


# ---- output that cannot be written: a reader that has gone, a full disk --------------------
def _headd_into(stdout: str, *args: str, timeout: float = 30.0) -> tuple[int, str]:
    """``headd ARGS`` with its output into a pipe whose reader has gone (``"closed"``) or
    into ``/dev/full``; the exit code and stderr. Killed if it does not end in time."""
    if stdout == "closed":
        target: Any = subprocess.PIPE
    else:
        target = open(stdout, "w")
    proc = subprocess.Popen([sys.executable, "-m", "headd", *args], stdout=target,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT)
    if stdout == "closed":
        proc.stdout.close()                   # the reader goes before anything is written
    else:
        target.close()
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
        raise AssertionError(f"headd {' '.join(args)} did not end: {err[-2000:]}") from None
    return proc.returncode, err


def _assert_output_failure(stdout: str, code: int, err: str, command: str) -> None:
    if stdout == "closed":                        # the reader has gone: nothing to say
        assert code == 141 and err == "", err
    else:
        assert code == 1, err
        assert err.splitlines() == [f"headd {command}: cannot write the output: No space "
                                    "left on device"], err


@pytest.mark.parametrize("stdout", ["closed", "/dev/full"])
def test_config_show_into_a_gone_reader_or_a_full_disk_ends_without_a_traceback(stdout):
    code, err = _headd_into(stdout, "config", "show")
    _assert_output_failure(stdout, code, err, "config show")


@pytest.fixture(scope="module")
def serving_daemon() -> Iterator[str]:
    from tests.conftest import free_port
    from tests.headd.test_bus import start_daemon

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    d, thread = start_daemon([endpoint])
    yield endpoint
    d.shutdown()
    thread.join(timeout=10)


@pytest.mark.parametrize("stdout", ["closed", "/dev/full"])
def test_status_into_a_gone_reader_or_a_full_disk_ends_without_a_traceback(stdout,
                                                                           serving_daemon):
    code, err = _headd_into(stdout, "status", "--connect", serving_daemon)
    _assert_output_failure(stdout, code, err, "status")


@pytest.mark.parametrize("stdout", ["closed", "/dev/full"])
def test_watch_into_a_gone_reader_or_a_full_disk_ends_at_once(stdout, serving_daemon):
    t0 = time.monotonic()
    code, err = _headd_into(stdout, "watch", "--count", "3", "--connect", serving_daemon,
                            timeout=15.0)
    _assert_output_failure(stdout, code, err, "watch")
    assert time.monotonic() - t0 < 15.0


# ---- figures that cannot be written (root is not stopped by chmod: a path under a file) ---
@pytest.mark.parametrize("args,command", [
    (["explore", "--scene", "plane", "--azimuth", "0:5", "--plot", "{out}/explore.png"],
     "explore"),
    (["explore", "--scene", "plane", "--azimuth", "0:5", "--json", "--plot",
      "{out}/explore.png"], "explore"),
    (["experiment", "step-response", "--cycles", "5", "--plot", "{out}/step.png"],
     "experiment step-response"),
    (["experiment", "linear-unit", "--positions", "1", "--objects", "1", "--quiet",
      "--plot-dir", "{out}/figures"], "experiment linear-unit"),
    (["vision", "--synthetic", "3", "--out", "{out}/figures"], "vision"),
])
def test_a_figure_that_cannot_be_written_fails_in_one_line_and_is_not_claimed(tmp_path, args,
                                                                            command):
    blocker = tmp_path / "plain-file"
    blocker.write_text("not a directory")
    args = [a.format(out=blocker) for a in args]
    result = headd(*args, timeout=120)
    assert result.returncode == 1
    assert "Traceback" not in result.stderr
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith(f"headd {command}: cannot ") and f"{blocker}/" in last
    assert last.endswith(": Not a directory"), last
    assert "polar plot:" not in result.stdout and "curves:" not in result.stdout
    assert "figure:" not in result.stdout
    if "--json" in args:
        assert json.loads(result.stdout)["plot"] is None
    assert [p.name for p in tmp_path.iterdir()] == ["plain-file"]
