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
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from headd.drivers.clock import WALL_CLOCK
from headd.drivers.errors import NotAvailableError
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
    (b"err 13\n", ["err is not simulated by the in-process simulator",
                   "disconnect SECONDS, reset, none, status"]),
    (b"beyond\n", ["beyond is not simulated", 'motion.backend = "sim"']),
    (b"disconnect 0\n", ["(0, 3600]"]),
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


def test_disconnect_on_the_socket_leaves_the_controller_unanswering_that_long(controller,
                                                                              short_dir):
    path = short_dir / "faults"
    (out,) = ask(path, b"disconnect 0.5\n")
    assert out == {"ok": True, "fault": "disconnect 0.5", "active": ["disconnect"], "resets": 0}
    pulled = time.monotonic()
    with pytest.raises(NotAvailableError, match="its cable is out"):
        controller.read_state()
    with pytest.raises(NotAvailableError, match="its cable is out"):
        controller.reconnect()                       # opening answers nothing either
    while time.monotonic() - pulled < 0.6:
        time.sleep(0.05)
    controller.reconnect()                           # plugged back in by itself
    assert set(controller.read_state()) == set(KIEL.axes)
    assert ask(path, b"disconnect 60\n", b"none\n")[1]["active"] == []    # none: at once
    assert set(controller.read_state()) == set(KIEL.axes)


def test_headd_run_on_fast_time_recovers_from_a_disconnect_in_its_backoffs_few_attempts(
        short_dir):
    """The cable is out SECONDS of the head's clock: on fast time the recovery's backoff
    waits are leapt over, and so is the cable's time out (on the wall clock it once took
    thousands of attempts, each a journal line, to outlast one second)."""
    from tests.headd.test_journal import fault_command, journal_daemon, shut_down

    faults = short_dir / "faults"
    config = short_dir / "head.toml"
    config.write_text(f'[zenoh]\nlisten = ["tcp/127.0.0.1:{free_port()}"]\n'
                      '[cameras]\nbackend = "none"\n'
                      '[daemon]\nreconnect_initial_s = 0.05\nreconnect_max_s = 0.5\n'
                      f'[sim]\ntime = "fast"\nfaults = "{faults}"\n')
    with journal_daemon(config) as (proc, journal):
        journal.until("serving on", 60)
        assert fault_command(faults, "disconnect 1")["active"] == ["disconnect"]
        journal.until("recovered from", 60)
        shut_down(proc, journal)
    attempts = [line for line in journal.lines if "recovery attempt" in line]
    # 0.05 + 0.1 + 0.2 + 0.4 + 0.5 s of backoff outlast the cable's second.
    assert 1 <= len(attempts) <= 8, "\n".join(journal.lines)
    assert journal.lines[-1].endswith(" 1 recoveries"), journal.lines[-1]
