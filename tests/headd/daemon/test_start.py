"""Start-up: ``headd run`` opens the bus, the controller and the cameras before the head
moves at all; a daemon that cannot serve fails in one line with the head where it was, and
what clients see until the head is homed. The real trc driver over the simulator's pty."""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator

import pytest

from headd.bus import Client
from headd.bus.messages import CommandError
from headd.config import parse_config
from headd.daemon import Daemon
from headd.drivers.clock import WALL_CLOCK
from headd.drivers.model import KIEL
from headd.sim.backend import SimStereoCamera
from headd.sim.mechanics import SimHead
from headd.sim.pmac_server import PmacServer
from headd.sim.scene import build_scene
from tests.conftest import POWER_ON, free_port

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
MOTION = re.compile(rb"HM|J[=:^]")       # homing or a jog to somewhere: the head moves
COMMAND = re.compile(rb"J|HM|K|=|\$")      # any line that acts (moves, stops, sets), not a query


def wait_for(condition: Callable[[], object], within_s: float, what: str) -> None:
    deadline = time.monotonic() + within_s
    while not condition():
        assert time.monotonic() < deadline, f"{what} within {within_s:g} s"
        time.sleep(0.02)


def headd_run(config: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "headd", "run", "--config", config],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def at_rest(head: SimHead) -> bool:
    with head.lock:
        head.update()
        return not any(a.moving or a.homing for a in head.axes.values())


def assert_head_untouched(server: PmacServer) -> None:
    """Nothing that moves reached the controller, and no axis moved or homed."""
    moves = [line for line in server.lines if MOTION.search(line)]
    assert moves == [], moves
    for name, axis in server.head.by_name.items():
        assert axis.actual == pytest.approx(POWER_ON[name] * axis.spec.counts_per_deg)
        assert not axis.homed and not axis.homing


def test_a_second_daemon_on_a_port_in_use_fails_in_one_line_and_never_moves(pmac_server,
                                                                              tmp_path):
    with socket.socket() as taken:               # another program has the port
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        endpoint = f"tcp/127.0.0.1:{taken.getsockname()[1]}"
        config = tmp_path / "headd.toml"
        config.write_text(f'[motion]\nbackend = "trc"\nport = "{pmac_server.port}"\n'
                          f'[zenoh]\nlisten = ["{endpoint}"]\n')
        result = headd_run(str(config))
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("headd run: cannot listen on " + endpoint)
    assert "address already in use" in lines[0]
    assert f"change zenoh.listen in {config}" in lines[0]
    assert pmac_server.line_count == 0            # not even opened: no byte reached it
    assert_head_untouched(pmac_server)


def test_cameras_that_cannot_be_opened_fail_before_the_head_moves(pmac_server, tmp_path):
    missing = tmp_path / "video-left"
    config = tmp_path / "headd.toml"
    config.write_text(f'[motion]\nbackend = "trc"\nport = "{pmac_server.port}"\n'
                      f'[zenoh]\nlisten = ["tcp/127.0.0.1:{free_port()}"]\n'
                      f'[cameras]\nbackend = "v4l2"\nleft = "{missing}"\n'
                      f'right = "{tmp_path / "video-right"}"\n')
    result = headd_run(str(config))
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert f"left camera {missing}: no such device" in lines[0]
    assert pmac_server.line_count > 0             # the controller was identified ...
    assert_head_untouched(pmac_server)            # ... and nothing moved


@pytest.fixture
def slow_homing() -> Iterator[PmacServer]:
    """A head that powers up 12 deg from its home switch in pan: at the 2 deg/s the
    config below gives, homing takes about 6 s."""
    head = SimHead(KIEL, WALL_CLOCK, power_on_deg={**POWER_ON, "pan": 12.0})
    with PmacServer(head, baudrate=115200) as server:
        yield server


def test_until_homed_commands_are_refused_with_the_reason_and_a_stop_is_obeyed(slow_homing):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    # Cameras that render the simulated head: fixate and explore have an explorer.
    cameras = SimStereoCamera(KIEL, slow_homing.head, build_scene("lab"), clock=WALL_CLOCK)
    d = Daemon(parse_config({
        "motion": {"backend": "trc", "port": slow_homing.port, "timeout_s": 0.2},
        "axes": {"pan": {"speed_deg_s": 2.0}},
        "zenoh": {"listen": [endpoint]}, "daemon": {"explore_on_start": False}}),
        cameras=cameras)
    thread = threading.Thread(target=d.run, daemon=True)
    thread.start()
    pan = slow_homing.head.by_name["pan"]
    client: Client | None = None
    try:
        wait_for(lambda: d.mode == "homing" and pan.homing, 20, "homing under way")
        client = Client("sim", endpoint)
        states: list[dict] = []
        sub = client.subscribe("headd/sim/state", lambda key, message: states.append(message))
        for command in ("home", "explore", "fixate"):
            payload = {"azimuth_deg": 0.0, "elevation_deg": 0.0} if command == "fixate" else None
            with pytest.raises(CommandError, match=rf"^{command}: the daemon is starting "
                               r"\(homing the head\); try again when it is idle"):
                client.call(command, payload)
        assert client.call("status")["mode"] == "homing"
        wait_for(lambda: any(m["mode"] == "homing" for m in states), 5,
                 "the state published while homing")
        assert not d.ready.is_set() and pan.homing
        # A stop is obeyed even now: the homing ends where the axis is.
        reply = client.call("stop")
        assert reply["stopped"] and reply["was"] == "homing"
        wait_for(lambda: at_rest(slow_homing.head), 2, "every axis stopped")
        assert not pan.homed and pan.actual / pan.spec.counts_per_deg > 3.0
        wait_for(d.ready.is_set, 5, "the daemon serving, unhomed")
        status = client.call("status")
        assert status["mode"] == "idle" and not status["axes"]["pan"]["homed"]
        # The daemon refuses what needs a homed head itself, before anything is sent.
        count = slow_homing.line_count
        for command, payload in (("fixate", {"azimuth_deg": 0.0, "elevation_deg": 0.0}),
                                 ("explore", None)):
            with pytest.raises(CommandError, match=rf"^{command}: pan(, \w+)* not homed \(the "
                               r"controller was reset, or a stop ended its homing\); send "
                               r"home first$"):
                client.call(command, payload)
        time.sleep(0.3)
        sent = list(slow_homing.lines)[count - slow_homing.line_count:]
        assert [line for line in sent if COMMAND.search(line)] == []
        assert d.current is None and at_rest(slow_homing.head)
        client.call("home", timeout_s=30)            # and home is taken again
        assert pan.homed
        sub.undeclare()
    finally:
        if client is not None:
            client.close()
        d.shutdown()
        thread.join(timeout=10)
    assert not thread.is_alive()


class _CamerasThatFailToClose(SimStereoCamera):
    def close(self) -> None:
        super().close()
        raise RuntimeError("the device hung up")


def test_a_part_that_fails_to_close_leaves_the_others_closed(caplog):
    from headd.sim.backend import SimController

    head = SimHead(KIEL, WALL_CLOCK)
    motion = SimController(KIEL, head=head)
    cameras = _CamerasThatFailToClose(KIEL, head, build_scene("lab"), clock=WALL_CLOCK)
    d = Daemon(parse_config({"zenoh": {"listen": [f"tcp/127.0.0.1:{free_port()}"]},
                             "daemon": {"explore_on_start": False}}),
               motion=motion, cameras=cameras)
    thread = threading.Thread(target=d.run, daemon=True)
    thread.start()
    assert d.ready.wait(timeout=60), d.error
    bus = d.bus
    d.shutdown()
    thread.join(timeout=20)
    assert not thread.is_alive() and d.mode == "stopped"
    assert bus is not None and bus.session is None and not motion.is_open
    assert "the device hung up" in caplog.text


def test_a_stop_before_the_controller_is_open_keeps_the_head_from_homing(pmac_server):
    """A stop taken while the controller is still being opened (here: one that answers
    each line 1 s late) is answered at once and keeps the homing to come from starting:
    no HM reaches the controller, no axis moves, the daemon serves unhomed."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    pmac_server.faults.delay_s = 1.0
    d = Daemon(parse_config({
        "motion": {"backend": "trc", "port": pmac_server.port, "timeout_s": 1.5,
                   "retries": 0},
        "zenoh": {"listen": [endpoint]}, "cameras": {"backend": "none"},
        "daemon": {"explore_on_start": False}}))
    thread = threading.Thread(target=d.run, daemon=True)
    thread.start()
    client: Client | None = None
    try:
        wait_for(lambda: d.motion is not None, 20, "the bus open, the controller opening")
        client = Client("sim", endpoint)
        reply = client.call("stop")
        opened = d.motion.is_open
        pmac_server.faults.delay_s = 0.0
        assert reply["stopped"] and not opened         # taken before the open, by the gate
        wait_for(d.ready.is_set, 20, "the daemon serving")
        status = client.call("status")
        assert status["mode"] == "idle"
        assert not any(axis["homed"] for axis in status["axes"].values())
        time.sleep(0.3)
        assert_head_untouched(pmac_server)
    finally:
        pmac_server.faults.delay_s = 0.0
        if client is not None:
            client.close()
        d.shutdown()
        thread.join(timeout=10)
    assert not thread.is_alive()
