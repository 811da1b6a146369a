"""The in-process simulator's fault commands on its ``[sim] faults`` socket: a real Unix
socket, a plain client on it, the simulated controller's axes as they really are."""

from __future__ import annotations

import json
import os
import socket
import stat
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from headd.drivers.clock import WALL_CLOCK
from headd.drivers.model import KIEL
from headd.sim.backend import SimController
from headd.sim.fault_socket import LONGEST_LINE, FaultSocket, FaultSocketError
from tests.conftest import ROOT, free_port


@pytest.fixture
def short_dir() -> Iterator[Path]:
    """A directory whose socket paths fit sun_path (pytest's tmp_path may not)."""
    with tempfile.TemporaryDirectory(prefix="headd-") as name:
        yield Path(name)


@pytest.fixture
def controller(short_dir: Path) -> Iterator[SimController]:
    ctl = SimController(KIEL, clock=WALL_CLOCK,
                        faults=str(short_dir / "faults"))
    ctl.open()
    try:
        yield ctl
    finally:
        ctl.close()


def ask(path: Path, *lines: bytes) -> list[dict]:
    """Each line's answer, on one connection."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as client:
        client.settimeout(10)
        client.connect(str(path))
        stream = client.makefile("rwb")
        answers = []
        for line in lines:
            stream.write(line)
            stream.flush()
            answers.append(json.loads(stream.readline()))
        return answers


def test_reset_on_the_socket_loses_the_homing_of_the_in_process_controller(controller,
                                                                           short_dir):
    controller.activate()
    controller.home()
    assert controller.wait_homed(timeout_s=30)
    assert all(s.homed for s in controller.read_state().values())
    path = short_dir / "faults"
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600      # its owner's alone
    (reset,) = ask(path, b"reset\n")
    assert reset == {"ok": True, "fault": "reset", "active": [], "resets": 1}
    assert not any(s.homed for s in controller.read_state().values())
    assert controller.resets_detected == 1                   # what the daemon's supervisor sees
    (status,) = ask(path, b"status\n")
    assert status["ok"] and status["resets"] == 1
    assert {a["homed"] for a in status["axes"].values()} == {False}


@pytest.mark.parametrize("line,words", [
    (b"err 13\n", ["err is not simulated by the in-process simulator", "reset, none, status"]),
    (b"disconnect 2\n", ["disconnect is not simulated", 'motion.backend = "sim"']),
    (b"explode\n", ["unknown fault command 'explode'"]),
    (b"reset now\n", ["reset takes no argument, got 'now'"]),
    (b"\xff\xfe\n", ["unknown fault command"]),
    (b"x" * (LONGEST_LINE + 10) + b"\n", [f"over {LONGEST_LINE} bytes"]),
])
def test_a_bad_command_on_the_socket_gets_one_clear_error_and_changes_nothing(
        controller, short_dir, line, words):
    before = controller.head.resets
    bad, after = ask(short_dir / "faults", line, b"status\n")
    assert bad["ok"] is False and all(w in bad["error"] for w in words), bad
    assert after["ok"] and after["resets"] == 0 and controller.head.resets == before


def test_the_socket_goes_with_the_controller_and_a_stale_one_is_replaced(short_dir):
    path = short_dir / "faults"
    stale = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    stale.bind(str(path))           # left by a killed daemon: bound, nobody listening
    stale.close()
    ctl = SimController(KIEL, faults=str(path))
    ctl.open()
    try:
        assert ask(path, b"none\n")[0]["ok"]
    finally:
        ctl.close()
    assert not path.exists()


def test_a_socket_in_use_or_a_file_in_the_way_is_refused_by_name(controller, short_dir):
    in_use = FaultSocket(str(short_dir / "faults"), controller)
    with pytest.raises(FaultSocketError, match="is in use by another simulator"):
        in_use.start()
    assert ask(short_dir / "faults", b"none\n")[0]["ok"]      # the first one still serves
    a_file = short_dir / "plain"
    a_file.write_text("mine\n")
    with pytest.raises(FaultSocketError, match="exists and is not a socket"):
        FaultSocket(str(a_file), controller).start()
    assert a_file.read_text() == "mine\n"
    with pytest.raises(FaultSocketError, match="at most 107 bytes"):
        FaultSocket("/tmp/" + "x" * 120, controller).start()
    with pytest.raises(FaultSocketError, match="No such file or directory"):
        FaultSocket(str(short_dir / "no" / "faults"), controller).start()


def test_a_reconnect_keeps_the_socket_and_its_client(controller, short_dir):
    """The daemon reconnects a controller whose link it lost; the fault socket is the
    simulator's, not the link's: a client connected before goes on after."""
    path = short_dir / "faults"
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as client:
        client.settimeout(10)
        client.connect(str(path))
        stream = client.makefile("rwb")
        controller.reconnect()
        stream.write(b"reset\n")
        stream.flush()
        assert json.loads(stream.readline())["resets"] == 1
    assert controller.head.resets == 1
    controller.close()
    assert not path.exists()


def test_headd_run_that_cannot_make_its_fault_socket_says_why_in_one_line(short_dir):
    in_the_way = short_dir / "faults"
    in_the_way.write_text("not a socket\n")
    config = short_dir / "head.toml"
    config.write_text(f'[zenoh]\nlisten = ["tcp/127.0.0.1:{free_port()}"]\n'
                      f'[cameras]\nbackend = "none"\n[sim]\nfaults = "{in_the_way}"\n')
    env = {k: v for k, v in os.environ.items() if k != "JOURNAL_STREAM"}
    run = subprocess.run([sys.executable, "-m", "headd", "run", "--config", str(config)],
                         cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    assert run.returncode == 1
    assert run.stderr.splitlines() == [
        f"headd run: sim.faults '{in_the_way}' exists and is not a socket"], run.stderr
    assert in_the_way.read_text() == "not a socket\n"
