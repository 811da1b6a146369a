"""The acceptance test of a misbehaving controller, end to end and as deployed: ``headd sim``
on a pty in one process, told what to do wrong on its stdin, ``headd run`` on the trc
driver in another, a Zenoh client in this one. Within 2 s of the fault the bus says what is
wrong, the axes have been told to stop and jobs are refused; within 2 s of ``none`` the
head is idle and homed again."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator

import pytest

from headd.bus import Client
from headd.bus.messages import CommandError
from tests.conftest import free_port, until_serving

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
STOP_ALL = "#1J/ #2J/ #3J/ #4J/"


class Simulator:
    """``headd sim`` in a subprocess, with its fault commands on stdin."""

    def __init__(self, link: str) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "headd", "sim", "--link", link],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.DEVNULL, text=True, cwd=ROOT)
        self.info = self._answer("its first line")

    def fault(self, line: str) -> dict:
        assert self.proc.stdin is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        answer = self._answer(repr(line))
        assert answer["ok"], answer
        return answer

    def _answer(self, what: str) -> dict:
        assert self.proc.stdout is not None
        ready, _, _ = select.select([self.proc.stdout], [], [], 10.0)
        assert ready, f"headd sim did not answer {what} within 10 s"
        return json.loads(self.proc.stdout.readline())

    def close(self) -> None:
        self.proc.send_signal(signal.SIGTERM)
        try:
            assert self.proc.wait(timeout=5) == 0
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()


@pytest.fixture
def rig(tmp_path) -> Iterator[tuple[Simulator, Client, list[tuple[float, dict]]]]:
    """The simulator, the daemon on it (serving), a client and the states it receives
    (arrival time, message)."""
    sim = Simulator(str(tmp_path / "ttyTRC"))
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    config = tmp_path / "headd.toml"
    config.write_text(f'[head]\nname = "acc"\n'
                      f'[motion]\nbackend = "trc"\nport = "{sim.info["link"]}"\n'
                      'timeout_s = 0.2\n'
                      '[cameras]\nbackend = "none"\n'
                      f'[zenoh]\nlisten = ["{endpoint}"]\n'
                      '[daemon]\nexplore_on_start = false\nreconnect_initial_s = 0.05\n'
                      'reconnect_max_s = 0.5\n')
    daemon = subprocess.Popen([sys.executable, "-m", "headd", "run", "--config", str(config)],
                              stderr=subprocess.PIPE, text=True, cwd=ROOT)
    log: list[str] = []
    try:
        assert daemon.stderr is not None
        first = until_serving(daemon)
        assert "serving" in first[-1], first
        # Its warnings go on coming: read them, or the pipe fills up.
        threading.Thread(target=lambda: log.extend(daemon.stderr), daemon=True).start()
        client = Client("acc", endpoint)
        states: list[tuple[float, dict]] = []
        sub = client.subscribe("headd/acc/state",
                               lambda key, message: states.append((time.monotonic(), message)))
        try:
            yield sim, client, states
        finally:
            sub.undeclare()
            client.close()
        daemon.send_signal(signal.SIGINT)
        assert daemon.wait(timeout=10) == 0, "".join(log[-20:])
    finally:
        if daemon.poll() is None:
            daemon.kill()
            daemon.wait()
        sim.close()


def first_state(states: list[tuple[float, dict]], since: float, within_s: float,
                what: str, condition: Callable[[dict], bool]) -> dict:
    """The first state received after ``since`` that meets ``condition``, waiting up to
    ``within_s`` from ``since`` for it."""
    while True:
        for t, message in list(states):
            if t >= since and condition(message):
                assert t - since <= within_s, f"{what} took {t - since:.2f} s"
                return message
        assert time.monotonic() - since < within_s, f"no state with {what} within {within_s:g} s"
        time.sleep(0.02)


@pytest.mark.parametrize("fault,words", [
    ("err 3", ["the controller refuses every request", "ERR003 unknown command"]),
    ("beyond", ["the controller reports impossible positions", "pan reads 4999.995 deg"]),
    ("stale", ["the controller's replies do not fit the requests", "another request"]),
])
def test_a_misbehaving_controller_is_reported_stopped_refused_and_recovered(rig, fault, words):
    sim, client, states = rig
    first_state(states, time.monotonic() - 60.0, 90.0, "the head idle and homed",
                lambda m: m["mode"] == "idle" and all(a["homed"] for a in m["axes"].values()))
    t_fault = time.monotonic()
    lines_before = sim.fault(fault)["lines"]
    message = first_state(states, t_fault, 2.0, "a fault", lambda m: m["mode"] == "fault")
    for word in words:
        assert word in message["fault"]["reason"]
    # Every axis was told to stop once the fault was known (a refusing controller may not
    # obey; the others do). The state that says "fault" is published as the stop is sent:
    # on a loaded machine the stop may reach the simulator a little after it.
    deadline = time.monotonic() + 2.0
    while True:
        seen = sim.fault("status")["last_lines"]
        if any(n > lines_before and line == STOP_ALL for n, line in seen):
            break
        assert time.monotonic() < deadline, f"no stop of every axis within 2 s: {seen}"
        time.sleep(0.05)
    with pytest.raises(CommandError, match="recovering from a fault") as refused:
        client.call("home", timeout_s=10)
    assert words[0] in str(refused.value)
    time.sleep(1.0)                              # the fault lasts: no state passes for good
    assert all(m["mode"] == "fault" for t, m in states if t > t_fault + 2.0)
    t_none = time.monotonic()
    sim.fault("none")
    first_state(states, t_none, 2.0, "the head idle, no fault, homed",
                lambda m: m["mode"] == "idle" and m["fault"] is None
                and all(a["homed"] for a in m["axes"].values()))
    assert client.call("status")["recovery"]["recoveries"] == 1
