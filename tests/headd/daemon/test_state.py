"""The daemon's shared state: the mode and what systemd is told of it (a real AF_UNIX
datagram socket), and the counters ``status`` reports."""

from __future__ import annotations

import json
import socket

from headd.config import parse_config
from headd.daemon import Daemon, Mode
from headd.daemon.state import DaemonState, Fault
from headd.systemd import Notifier


def manager_socket(path: str) -> socket.socket:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    sock.settimeout(0.2)
    return sock


def received(sock: socket.socket) -> list[str]:
    messages = []
    while True:
        try:
            messages.append(sock.recv(4096).decode())
        except TimeoutError:
            return messages


def test_each_change_of_mode_is_announced_once_and_a_stay_only_when_asked(tmp_path):
    address = str(tmp_path / "notify")
    with manager_socket(address) as sock:
        state = DaemonState(parse_config({}), Notifier(address))
        assert state.mode is Mode.STARTING
        state.set_mode(Mode.HOMING)
        assert received(sock) == ["STATUS=homing the head"]
        state.set_mode(Mode.HOMING)                   # no change: nothing to say
        assert received(sock) == []
        state.fault = Fault("the controller does not answer: no reply", attempts=1)
        state.set_mode(Mode.FAULT, announce=True)     # a change, announced once
        assert received(sock) == ["STATUS=fault: the controller does not answer: no reply; "
                                  "recovering (attempt 2)"]
        state.fault.attempts = 2
        state.set_mode(Mode.FAULT, announce=True)     # the same mode, a new attempt
        assert received(sock) == ["STATUS=fault: the controller does not answer: no reply; "
                                  "recovering (attempt 3)"]
        state.fault = None
        state.set_mode(Mode.IDLE)
        assert received(sock) == ["STATUS=idle: head 'sim' serving on tcp/127.0.0.1:7447; "
                                  "0 depth points, 0 recoveries"]


def test_the_mode_is_published_as_its_text():
    assert [m.value for m in Mode] == ["starting", "homing", "idle", "exploring", "fixating",
                                       "moving", "fault", "stopping", "stopped"]
    assert json.dumps({"mode": Mode.FAULT.value}) == '{"mode": "fault"}'
    assert Mode.IDLE == "idle" and f"{Mode.HOMING}" == "homing"


def test_status_reports_the_recovery_counters_by_their_names():
    d = Daemon(parse_config({}))                      # not started: nothing is opened
    status = d.cmd_status({})
    assert status["mode"] == "starting" and status["axes"] == {}
    assert list(status["recovery"].items()) == [
        ("link_faults", 0), ("homing_lost", 0), ("recoveries", 0), ("rehomed", 0),
        ("rehoming_stopped", 0), ("transient_errors", 0), ("stalls", 0),
        ("longest_recovery_s", 0.0), ("last_recovery_s", None)]
    d.recovery_stats.recovered(1.23456)
    d.recovery_stats.recovered(0.5)
    assert {k: v for k, v in d.cmd_status({})["recovery"].items() if "recover" in k} == {
        "recoveries": 2, "longest_recovery_s": 1.235, "last_recovery_s": 0.5}
