"""Every client command that starts motion stops the motion it started when it is
interrupted or gives up waiting, and says so (issue 28, defect 4 and Done-when 5): the
real ``headd`` as a subprocess, a real daemon of the simulated head (with its cameras) on
Zenoh loopback; Ctrl-C (and SIGTERM, SIGHUP) leaves the daemon idle within 1 s, and a
timeout says whether the daemon answered. On main the daemon went on moving or exploring."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections.abc import Iterator

import pytest

from headd.bus import Client
from headd.daemon import Daemon
from tests.conftest import ROOT, default_sigint, motion_daemon


@pytest.fixture(scope="module")
def daemon() -> Iterator[tuple[Daemon, str]]:
    with motion_daemon(cameras=True) as pair:       # cameras: explore and fixate need them
        yield pair


@pytest.fixture
def client(daemon) -> Iterator[Client]:
    d, endpoint = daemon
    c = Client("sim", endpoint)
    wait_for(lambda: d.mode.value == "idle" and d.current is None, 30, "idle to begin with")
    yield c
    c.call("stop")
    wait_for(lambda: d.mode.value == "idle", 10, "idle at the end")
    c.close()


def wait_for(predicate, within_s: float, what: str) -> float:
    """Poll until ``predicate``; the seconds it took."""
    t0 = time.monotonic()
    while not predicate():
        assert time.monotonic() - t0 < within_s, f"not {what} within {within_s:g} s"
        time.sleep(0.005)
    return time.monotonic() - t0


def headd(endpoint: str, *args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "headd", *args, "--connect", endpoint],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=default_sigint)


def pan_deg(d: Daemon) -> float:
    head = d.motion.head
    with head.lock:
        head.update()
        axis = head.by_name["pan"]
        return axis.actual / axis.spec.counts_per_deg


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_a_signal_to_headd_move_stops_the_move_it_started(daemon, client, signum):
    d, endpoint = daemon
    move = headd(endpoint, "move", "--speed", "0.01", "pan=80")
    wait_for(lambda: d.mode.value == "moving", 30, "moving")
    job = d.current.id
    move.send_signal(signum)
    took = wait_for(lambda: d.mode.value == "idle", 1.0, "idle after the signal")
    _, err = move.communicate(timeout=10)
    assert move.returncode == 128 + signum, err
    assert f"headd move: stopped move job {job}, which this command started" in err
    held = pan_deg(d)
    time.sleep(0.3)
    assert pan_deg(d) == pytest.approx(held, abs=0.01) and held < 10.0
    print(f"{signal.Signals(signum).name}: the daemon idle {took:.3f} s after it")


def test_a_move_given_up_waiting_for_stops_it_and_says_the_daemon_answered(daemon, client):
    d, endpoint = daemon
    move = headd(endpoint, "move", "--speed", "0.01", "--timeout", "2", "pan=80")
    _, err = move.communicate(timeout=30)
    assert move.returncode == 1
    assert ("the daemon did not answer move within 2 s, though it answers its status: "
            "stopped move job") in err, err
    assert d.mode.value == "idle" and pan_deg(d) < 10.0


def test_ctrl_c_on_headd_fixate_stops_the_fixation(daemon, client):
    d, endpoint = daemon
    client.call("move", {"axes": {"pan": -80.0}}, timeout_s=30)
    fixate = headd(endpoint, "fixate", "60", "0")        # 140 deg of pan to go first
    wait_for(lambda: d.mode.value == "fixating", 30, "fixating")
    job = d.current.id
    fixate.send_signal(signal.SIGINT)
    wait_for(lambda: d.mode.value == "idle", 1.0, "idle after Ctrl-C")
    _, err = fixate.communicate(timeout=10)
    assert fixate.returncode == 130, err
    assert f"stopped fixate job {job}, which this command started" in err
    assert pan_deg(d) < 55.0


def test_ctrl_c_on_headd_explore_stops_the_exploration(daemon, client):
    d, endpoint = daemon
    explore = headd(endpoint, "explore")
    wait_for(lambda: d.mode.value == "exploring", 30, "exploring")
    job = d.current.id
    time.sleep(0.5)
    explore.send_signal(signal.SIGINT)
    wait_for(lambda: d.mode.value == "idle", 1.0, "idle after Ctrl-C")
    _, err = explore.communicate(timeout=10)
    assert explore.returncode == 130, err
    assert f"headd explore: stopped explore job {job}, which this command started" in err


def test_an_interrupted_client_stops_nothing_it_did_not_start(daemon, client):
    """Another client's move runs; ``headd home`` is refused as busy and a ``stop`` of
    another job number stops nothing: the move goes on."""
    d, endpoint = daemon
    reply = client.call("move", {"axes": {"pan": 60.0}, "speed": 0.02, "wait": False})
    wait_for(lambda: d.mode.value == "moving", 10, "moving")
    home = headd(endpoint, "home")
    _, err = home.communicate(timeout=30)
    assert home.returncode == 1 and "busy (move)" in err
    other = client.call("stop", {"job": reply["job"] + 1})
    assert other["stopped"] is False
    assert other["note"].startswith(f"job {reply['job'] + 1} is not queued or running")
    before = pan_deg(d)
    time.sleep(0.3)
    assert d.mode.value == "moving" and pan_deg(d) > before
    assert client.call("stop", {"job": reply["job"]})["stopped"] is True
    wait_for(lambda: d.mode.value == "idle", 1.0, "idle after the stop of its job")


def test_an_exploration_given_up_waiting_for_is_stopped_and_said(daemon, client):
    d, endpoint = daemon
    explore = headd(endpoint, "explore", "--seconds", "1")
    _, err = explore.communicate(timeout=60)
    assert explore.returncode == 1
    assert "did not finish within 1 s; stopped explore job" in err, err
    # The stop's reply comes once the axes are stopped; the job's thread then unwinds (a
    # view's dense map under way ends first): idle within a bound far under the
    # exploration's own 14 s, not at the instant the client exits (CI saw 'exploring').
    wait_for(lambda: d.mode.value == "idle", 3.0, "the daemon idle after the stop")


def test_a_command_that_finds_no_daemon_says_it_was_not_sent(daemon):
    """The status asked first (for ``last_job``) unanswered: one line saying so, and that
    the move was not sent (not a bare "no daemon answered status")."""
    _, endpoint = daemon
    move = headd(endpoint, "move", "--head", "nobody", "pan=1")
    _, err = move.communicate(timeout=60)
    assert move.returncode == 1
    assert err.count("\n") == 1 and "no daemon 'nobody' answered status" in err, err
    assert err.rstrip().endswith(": move not sent"), err
