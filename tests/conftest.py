"""Fixtures shared by the suite: the pty simulator and drivers opened on it; and the
helpers tests in several folders use: the tree's root, ``headd`` run as a user would, a
raw exchange with a simulated controller."""

from __future__ import annotations

import functools
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

import pytest
import serial

from headd.drivers.clock import WALL_CLOCK
from headd.drivers.dialect import builtin_dialect, parse_dialect
from headd.drivers.model import KIEL
from headd.drivers.pmac import PmacDialect
from headd.drivers.trc import TrcController
from headd.sim.mechanics import SimHead
from headd.sim.pmac_server import PmacServer

if TYPE_CHECKING:                 # imported by the fixtures that use them, when used
    from headd.config import Config
    from headd.daemon import Daemon
    from headd.drivers.modbus import ModbusController
    from headd.sim.modbus_server import ModbusServer

# Power-on joint angles away from the home switch, so that homing has to move.
POWER_ON = {"pan": 3.0, "tilt": -2.0, "left_vergence": 1.5, "right_vergence": -1.0}
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BUILTIN_DIALECT_FILE = Path(ROOT) / "drivers" / "pmac.toml"
# A lab's controller that differs: the built-in table with the kill and the jog speed
# renamed (the jog speed from an I-variable to a command of the addressed motor) and
# another error reply (STX, not BEL, and its own words).
DIALECT_CHANGES = (('kill = "K"', 'kill = "KILL"'),
                   ('jog_speed = "I{motor}22"', 'jog_speed = "JS"'),
                   ('set_jog_speed = "I{motor}22={value}"', 'set_jog_speed = "JS={value}"'),
                   ('error = "\\u0007ERR{code}\\r"', 'error = "\\u0002ERROR {code}\\r"'))


def headd(*args: str, timeout: float = 30.0, cwd: str | os.PathLike[str] = ROOT,
          env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    """``python -m headd ARGS`` in a subprocess, as a user would run it: its output."""
    return subprocess.run([sys.executable, "-m", "headd", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd, env=env)


def raw_reply(port: serial.Serial, line: bytes, dialect: PmacDialect | None = None) -> bytes:
    """Send one command line to a simulated PMAC controller; its whole reply (ACK-ended,
    or BEL ... CR for an error; in ``dialect``'s bytes, by default the built-in one's),
    garbled or not."""
    d = dialect or builtin_dialect()
    error_start, error_end = d.table.error[0].encode(), d.table.error[-1].encode()
    port.reset_input_buffer()
    port.write(line + d.line_end)
    buf = b""
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        buf += port.read(port.in_waiting or 1)
        if buf.endswith(d.reply_end) or (error_start in buf and buf.endswith(error_end)):
            return buf
    raise AssertionError(f"no reply to {line!r}: {buf!r}")


def altered_dialect_text() -> str:
    """The text of the altered dialect's file: the built-in one with DIALECT_CHANGES."""
    text = BUILTIN_DIALECT_FILE.read_text(encoding="utf-8")
    for old, new in DIALECT_CHANGES:
        assert text.count(old) == 1, f"{old!r} is not once in {BUILTIN_DIALECT_FILE}"
        text = text.replace(old, new)
    return text


@functools.cache
def altered_dialect() -> PmacDialect:
    return parse_dialect(altered_dialect_text(), "altered.toml")


@pytest.fixture
def dialect() -> PmacDialect:
    """The dialect the simulated controller and the driver speak: the built-in one
    (tests/drivers/test_trc.py runs its tests in the altered one too)."""
    return builtin_dialect()


@pytest.fixture
def built_rigs(monkeypatch: pytest.MonkeyPatch) -> list:
    """Every SimRig the code under test builds, in order, to look at afterwards."""
    from headd.simrig import SimRig

    built: list = []
    real_build = SimRig.build

    def build(*args, **kwargs):
        built.append(real_build(*args, **kwargs))
        return built[-1]

    monkeypatch.setattr(SimRig, "build", build)
    return built


@pytest.fixture
def sim_head() -> SimHead:
    return SimHead(KIEL, WALL_CLOCK, power_on_deg=POWER_ON)


@pytest.fixture
def pmac_server(sim_head: SimHead, tmp_path, dialect: PmacDialect) -> Iterator[PmacServer]:
    server = PmacServer(sim_head, baudrate=115200, link_path=str(tmp_path / "ttyTRC"),
                        dialect=dialect)
    server.start()
    yield server
    server.stop()


@pytest.fixture
def trc(pmac_server: PmacServer, dialect: PmacDialect) -> Iterator[TrcController]:
    ctl = TrcController(KIEL, port=pmac_server.port, baudrate=115200, timeout_s=0.3,
                        dialect=dialect)
    ctl.open()
    yield ctl
    ctl.close()


@pytest.fixture
def homed_trc(trc: TrcController) -> TrcController:
    trc.activate()
    trc.home()
    trc.wait_homed(timeout_s=10.0)
    return trc


@contextmanager
def motion_daemon(cameras: bool = False) -> Iterator[tuple[Daemon, str]]:
    """A daemon of the simulated head, without cameras (``cameras``: with the simulated
    pair), serving on a free loopback port (homed and idle); shut down afterwards (again,
    if the test shut it down itself)."""
    from headd.config import parse_config

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with running_daemon(parse_config({
            "zenoh": {"listen": [endpoint]}, "daemon": {"explore_on_start": False},
            **({} if cameras else {"cameras": {"backend": "none"}})})) as d:
        yield d, endpoint


@contextmanager
def running_daemon(config: Config) -> Iterator[Daemon]:
    """The daemon of ``config`` on a thread, once it is ready; shut down afterwards."""
    from headd.daemon import Daemon

    d = Daemon(config)
    thread = threading.Thread(target=d.run, daemon=True)
    thread.start()
    try:
        assert d.ready.wait(timeout=60), d.error
        yield d
    finally:
        d.shutdown()
        thread.join(timeout=10)


def default_sigint() -> None:
    """A child's Ctrl-C as a terminal's: SIGINT to its default (a shell that started the
    tests in the background has them ignore it, and a child would inherit that)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


# Zenoh's own port: the daemon's built-in zenoh.listen, and ROS 2's rmw_zenoh router's.
ZENOH_DEFAULT_PORT = 7447
# Another Zenoh program (a peer, scouting off) on 127.0.0.1:ZENOH_DEFAULT_PORT until its stdin
# closes; if that port is taken already, it says so and ends (the same condition).
_HOLD_DEFAULT_PORT = f"""
import sys, zenoh
cfg = zenoh.Config()
cfg.insert_json5("mode", '"peer"')
cfg.insert_json5("scouting/multicast/enabled", "false")
cfg.insert_json5("listen/endpoints", '["tcp/127.0.0.1:{ZENOH_DEFAULT_PORT}"]')
try:
    session = zenoh.open(cfg)
except zenoh.ZError as err:
    print("taken already:", str(err).splitlines()[0], flush=True)
    sys.exit(0)
print("listening", flush=True)
sys.stdin.read()
session.close()
"""
_DEFAULT_PORT_HOLDER = pytest.StashKey[subprocess.Popen]()


def pytest_configure(config: pytest.Config) -> None:
    """While the suite runs, another Zenoh program listens on the default port, as on a
    machine with a headd of its own or a ROS 2 robot's router: no test may need it free
    (nor connect there by default). Started once, by xdist's controller for its workers."""
    if hasattr(config, "workerinput"):
        return
    holder = subprocess.Popen([sys.executable, "-c", _HOLD_DEFAULT_PORT], text=True,
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    assert holder.stdout is not None
    said = holder.stdout.readline().strip()
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.settimeout(5.0)
        taken = probe.connect_ex(("127.0.0.1", ZENOH_DEFAULT_PORT)) == 0
    if not taken:
        holder.kill()
        raise pytest.UsageError(f"nothing listens on 127.0.0.1:{ZENOH_DEFAULT_PORT}, and "
                                f"it could not be taken: {said!r}")
    config.stash[_DEFAULT_PORT_HOLDER] = holder


def pytest_unconfigure(config: pytest.Config) -> None:
    holder = config.stash.get(_DEFAULT_PORT_HOLDER, None)
    if holder is not None:
        stop_process(holder)


# A Zenoh router (as rmw_zenohd, or a lab's) on the endpoint it is given, until its stdin
# closes or it is killed.
_ROUTER = """
import json, sys, zenoh
cfg = zenoh.Config()
cfg.insert_json5("mode", '"router"')
cfg.insert_json5("scouting/multicast/enabled", "false")
cfg.insert_json5("listen/endpoints", json.dumps([sys.argv[1]]))
with zenoh.open(cfg):
    print("READY", flush=True)
    sys.stdin.read()
"""


def start_router(endpoint: str) -> subprocess.Popen:
    """A router process listening on ``endpoint``, once it listens; the caller ends it
    (``stop_process``, or a kill)."""
    router = subprocess.Popen([sys.executable, "-c", _ROUTER, endpoint], text=True,
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    assert router.stdout is not None
    assert router.stdout.readline().strip() == "READY"
    return router


def stop_process(process: subprocess.Popen) -> None:
    """A process that runs until its stdin closes, ended (killed if it will not)."""
    if process.stdin is not None:
        process.stdin.close()
    try:
        process.wait(timeout=10)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


def until_serving(proc: subprocess.Popen[str], timeout_s: float = 120.0) -> list[str]:
    """The lines ``headd run`` (``proc``) writes on its stderr up to the one that says it
    serves, which is the last (its journal says the homing and the calibration before);
    all it wrote if it ended first, or was killed for not serving within ``timeout_s``."""
    assert proc.stderr is not None
    timer = threading.Timer(timeout_s, proc.kill)
    timer.start()
    lines: list[str] = []
    try:
        for line in proc.stderr:
            lines.append(line)
            if "serving on" in line:
                break
    finally:
        timer.cancel()
    return lines


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def silent_pty() -> Iterator[str]:
    """A pty nobody answers on: a controller that is switched off."""
    master, slave = os.openpty()
    yield os.ttyname(slave)
    os.close(master)
    os.close(slave)


@pytest.fixture
def modbus_server(sim_head: SimHead) -> Iterator[ModbusServer]:
    """The simulated drives on Modbus TCP and RTU, answering at once."""
    from headd.sim.modbus_server import ModbusServer

    with ModbusServer(sim_head) as server:
        yield server


@pytest.fixture
def modbus(modbus_server) -> Iterator[ModbusController]:
    """The Modbus driver over TCP to the simulated drives, opened."""
    from headd.drivers.modbus import ModbusController

    ctl = ModbusController(KIEL, port=modbus_server.tcp_address, transport="tcp",
                           timeout_s=0.5, retries=0)
    ctl.open()
    yield ctl
    ctl.close()


@pytest.fixture
def homed_modbus(modbus) -> ModbusController:
    modbus.activate()
    modbus.home()
    modbus.wait_homed(timeout_s=10.0)
    return modbus
