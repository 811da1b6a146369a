"""Faults and recovery: the daemon on the real trc driver over the simulator's pty, a
real Zenoh session, real threads. The cable is pulled, the controller reset, the control
loop hung, a thread crashes: the axes stop, the bus says so, the daemon comes back."""

from __future__ import annotations

import itertools
import os
import re
import signal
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
from headd.sim.faults import answer_fault_line
from headd.sim.pmac_server import PmacServer
from headd.systemd import Notifier
from tests.conftest import free_port, until_serving

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))


def wait_for(condition: Callable[[], object], within_s: float, what: str) -> None:
    deadline = time.monotonic() + within_s
    while not condition():
        assert time.monotonic() < deadline, f"{what} within {within_s:g} s"
        time.sleep(0.02)


def run_daemon(data: dict, **kwargs: object) -> tuple[Daemon, threading.Thread, str]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    data = {**data, "zenoh": {"listen": [endpoint]}}
    data.setdefault("daemon", {})["explore_on_start"] = False
    daemon = Daemon(parse_config(data), **kwargs)
    thread = threading.Thread(target=daemon.run, daemon=True)
    thread.start()
    assert daemon.ready.wait(timeout=60), daemon.error
    return daemon, thread, endpoint


@pytest.fixture
def trc_daemon(pmac_server) -> Iterator[tuple[Daemon, str]]:
    d, thread, endpoint = run_daemon({
        "motion": {"backend": "trc", "port": pmac_server.port, "timeout_s": 0.2},
        "daemon": {"reconnect_initial_s": 0.05, "reconnect_max_s": 0.4}})
    yield d, endpoint
    d.shutdown()
    thread.join(timeout=10)
    assert not thread.is_alive()


def test_a_pulled_cable_stops_the_axes_says_so_and_the_link_comes_back(trc_daemon,
                                                                        pmac_server):
    d, endpoint = trc_daemon
    head = pmac_server.head
    client = Client("sim", endpoint)
    states: list[dict] = []
    sub = client.subscribe("headd/sim/state", lambda key, message: states.append(message))
    try:
        # A slow, long pan move is under way when the cable goes.
        d.motion.set_speed({"pan": 10.0})
        d.motion.move({"pan": 80.0})
        time.sleep(0.3)
        pmac_server.disconnect()
        wait_for(lambda: d.fault is not None, 5, "the daemon noticed the lost link")
        assert "serial link" in d.fault.reason and "lost" in d.fault.reason
        wait_for(lambda: any(m["fault"] for m in states), 5, "a fault state on the bus")
        fault_state = next(m for m in states if m["fault"])
        assert fault_state["mode"] == "fault" and "serial link" in fault_state["fault"]["reason"]
        with pytest.raises(CommandError, match="recovering from a fault"):
            client.call("home")
        time.sleep(0.5)                                        # the cable stays out a while
        pmac_server.reconnect()
        wait_for(lambda: d.fault is None and d.mode == "idle", 10, "recovered")
        pan = head.by_name["pan"]
        wait_for(lambda: pan.vel == 0.0, 1, "pan stopped")       # it decelerates first
        assert pan.actual / pan.spec.counts_per_deg < 40.0
        status = client.call("status")
        assert status["recovery"]["recoveries"] == 1 and status["recovery"]["link_faults"] == 1
        assert status["fault"] is None and all(a["homed"] for a in status["axes"].values())
        assert d.recoveries[0] < 5.0
        client.call("home", timeout_s=30)                      # and it takes commands again
    finally:
        sub.undeclare()
        client.close()


def test_a_controller_reset_is_noticed_and_the_head_rehomed(trc_daemon, pmac_server):
    d, endpoint = trc_daemon
    d.motion.move({"pan": 20.0, "tilt": -10.0})
    d.motion.wait_in_position(timeout_s=5)
    pmac_server.trigger_reset()
    wait_for(lambda: d.recovery_stats.recoveries == 1, 20, "re-homed after the reset")
    assert d.recovery_stats.homing_lost == 1 and d.recovery_stats.rehomed == 1
    states = d.motion.read_state()
    assert all(s.homed for s in states.values())
    assert abs(states["pan"].position_deg) < 0.1 and d.mode == "idle"


def sent_to_the_axes(line: bytes) -> bool:
    """A line that commands (moves, stops, homes, kills, sets, resets), not one that asks."""
    return re.search(rb"J|HM|K|=|\$", line) is not None


def test_a_stop_sent_while_the_link_is_down_is_sent_first_and_keeps_the_head_from_homing(
        trc_daemon, pmac_server):
    d, _ = trc_daemon
    head = pmac_server.head
    d.motion.move({"pan": 20.0})
    d.motion.wait_in_position(timeout_s=5)
    pmac_server.disconnect()                           # the cable is pulled...
    wait_for(lambda: d.fault is not None, 5, "the daemon noticed the lost link")
    pmac_server.trigger_reset(banner=False)            # ...and the controller power-cycles
    reply = d.cmd_stop({})                             # accepted, kept for the link
    assert reply["stopped"] is True and reply["was"] == "fault"
    assert reply["sent"] is False and reply["pending"] is True
    assert "sent first when the link is back" in reply["note"]
    time.sleep(0.3)
    before = pmac_server.line_count
    pmac_server.reconnect()
    wait_for(lambda: d.fault is None and d.mode == "idle", 15, "recovered")
    after = list(pmac_server.lines)[before - pmac_server.line_count:]
    commands = [line for line in after if sent_to_the_axes(line)]
    assert commands[0] == b"#1J/ #2J/ #3J/ #4J/", after      # the stop, before all else...
    checked = next(i for i, line in enumerate(after) if line in (b"TYPE", b"VERSION"))
    assert commands[0] in after[:checked], after            # ...even the link's check
    assert not any(b"HM" in line for line in after)
    assert d.recovery_stats.rehoming_stopped == 1 and d.recovery_stats.rehomed == 0
    for _ in range(5):                                 # nothing homes on its own
        with head.lock:
            head.update()
            assert not any(a.homing or a.vel for a in head.by_name.values())
        time.sleep(0.1)
    assert d.cmd_stop({}) == {"stopped": True, "was": "idle", "sent": True, "pending": False}


STOP_ALL = b"#1J/ #2J/ #3J/ #4J/"


def lines_since(server, count: int) -> list[bytes]:
    """What reached the simulator after its first ``count`` lines."""
    return list(server.lines)[count - server.line_count:] if server.line_count > count else []


def true_deg(head, name: str) -> float:
    """Where the simulated axis really is (not what a controller reports)."""
    with head.lock:
        head.update()
        axis = head.by_name[name]
        return axis.actual / axis.spec.counts_per_deg


def moving(head, name: str) -> bool:
    with head.lock:
        head.update()
        return head.by_name[name].moving


@pytest.mark.parametrize("fault,words", [
    ("err 3", ["refuses every request: ERR003 unknown command"]),
    ("err 11", ["refuses every request: ERR011 previous move not finished"]),
    ("err 12", ["refuses every request: ERR012 motor open loop (killed)"]),
    ("err 13", ["refuses every request: ERR013 motor not activated"]),
    ("err 999", ["refuses every request: ERR999 unknown error"]),
    ("beyond", ["reports impossible positions: pan reads 4999.995 deg", "soft limits"]),
    ("stale", ["replies do not fit the requests", "a reply to another request"]),
])
def test_a_misbehaving_controller_is_a_fault_until_it_behaves(trc_daemon, pmac_server, fault,
                                                              words):
    d, _ = trc_daemon
    count = pmac_server.line_count
    assert answer_fault_line(pmac_server, fault)["ok"]
    wait_for(lambda: d.fault is not None and d.mode == "fault", 2, f"a fault after {fault!r}")
    for word in words:
        assert word in d.fault.reason
    assert d.cmd_status({})["fault"]["reason"] == d.fault.reason
    wait_for(lambda: STOP_ALL in lines_since(pmac_server, count), 2, "every axis told to stop")
    with pytest.raises(CommandError, match="recovering from a fault"):
        d.cmd_home({})
    wait_for(lambda: d.fault.attempts >= 2, 2, "attempts to recover that fail")
    assert d.mode == "fault"                          # nothing it says is taken meanwhile
    assert answer_fault_line(pmac_server, "none")["ok"]
    wait_for(lambda: d.fault is None and d.mode == "idle", 2, "recovered")
    assert all(s.homed for s in d.motion.read_state().values())
    assert d.recovery_stats.link_faults == 1 and d.recovery_stats.recoveries == 1


def test_a_single_refused_command_is_the_controllers_say_not_a_fault(trc_daemon, pmac_server):
    d, _ = trc_daemon
    head = pmac_server.head
    d.motion.set_speed({"pan": 10.0})
    d.motion.move({"pan": 60.0})                   # 6 s away
    count = pmac_server.line_count
    with pytest.raises(CommandError, match="ERR011 previous move not finished"):
        d.cmd_home({}).result(timeout=10)          # HM while pan moves: refused
    # The failed job stopped the axes: pan holds near where it was, not at 60 deg.
    assert STOP_ALL in lines_since(pmac_server, count)
    wait_for(lambda: not moving(head, "pan"), 2, "pan stopped")
    assert true_deg(head, "pan") < 10.0
    time.sleep(1.2)                                # past an idle check of the link
    assert d.fault is None and d.mode == "idle"
    assert d.recovery_stats.link_faults == d.recovery_stats.transient_errors == 0


def test_impossible_positions_are_never_published(trc_daemon, pmac_server):
    d, endpoint = trc_daemon
    client = Client("sim", endpoint)
    states: list[dict] = []
    sub = client.subscribe("headd/sim/state", lambda key, message: states.append(message))
    try:
        wait_for(lambda: len(states) >= 3, 5, "the state published")
        answer_fault_line(pmac_server, "beyond")
        wait_for(lambda: any(m["fault"] for m in states), 2, "a fault state on the bus")
        time.sleep(0.5)                                # and a while of it
        answer_fault_line(pmac_server, "none")
        wait_for(lambda: d.fault is None, 2, "recovered")
        time.sleep(0.3)
    finally:
        sub.undeclare()
        client.close()
    assert all(abs(a["position_deg"]) < 90.0 for m in states for a in m["axes"].values())
    assert [m["mode"] for m in states if m["fault"]] and states[-1]["fault"] is None


def test_a_silent_controller_is_retried_with_backoff_until_it_answers(trc_daemon, pmac_server):
    d, endpoint = trc_daemon
    pmac_server.disconnect()
    wait_for(lambda: d.fault is not None and d.fault.attempts >= 3, 10,
             "several reconnect attempts")
    pmac_server.reconnect()
    wait_for(lambda: d.fault is None, 10, "recovered")
    assert d.recovery_stats.recoveries == 1


def test_a_silent_controller_is_told_to_stop_while_it_is_silent(trc_daemon, pmac_server):
    """A broken transmit wire: the controller hears and acts, and answers nothing. The
    stop must reach it while the fault lasts, not once the link is back."""
    d, _ = trc_daemon
    head = pmac_server.head
    d.motion.set_speed({"pan": 10.0})
    d.motion.move({"pan": 80.0})                   # 8 s away
    wait_for(lambda: true_deg(head, "pan") > 0.5, 2, "pan under way")
    count = pmac_server.line_count
    assert answer_fault_line(pmac_server, "silent")["ok"]
    wait_for(lambda: d.fault is not None, 3, "the daemon noticed")
    assert "the controller does not answer" in d.fault.reason
    wait_for(lambda: STOP_ALL in lines_since(pmac_server, count), 2,
             "every axis told to stop while the controller is silent")
    wait_for(lambda: not moving(head, "pan"), 2, "pan stopped")
    assert true_deg(head, "pan") < 20.0 and d.fault is not None     # still silent
    assert answer_fault_line(pmac_server, "none")["ok"]
    wait_for(lambda: d.fault is None and d.mode == "idle", 5, "recovered")


def test_a_failed_recovery_attempt_stops_the_homing_it_started(pmac_server):
    """An attempt that re-homes a reset controller, and loses the link while the axes
    home, stops them before its backoff: they must not go on homing unwatched for it."""
    d, thread, _ = run_daemon({
        "motion": {"backend": "trc", "port": pmac_server.port, "timeout_s": 0.2,
                   "retries": 0},
        "axes": {"pan": {"speed_deg_s": 3.0}},
        "daemon": {"reconnect_initial_s": 5.0, "reconnect_max_s": 5.0}})
    head = pmac_server.head
    pan = head.by_name["pan"]
    try:
        with head.lock:
            # The head turned by hand to pan 12 deg while its controller rebooted: the
            # re-homing has 12 deg to go at 3 deg/s, 4 s.
            head.update()
            pan.actual = 12.0 * pan.spec.counts_per_deg
            pmac_server.trigger_reset()
        wait_for(lambda: pan.homing and moving(head, "pan"), 5, "the re-homing under way")
        assert answer_fault_line(pmac_server, "silent")["ok"]
        wait_for(lambda: d.fault is not None and d.fault.attempts >= 1, 2,
                 "the attempt failed")
        wait_for(lambda: not moving(head, "pan"), 1.5, "pan stopped by the failed attempt")
        assert not pan.homing and not pan.homed and true_deg(head, "pan") > 6.0
        assert d.fault is not None                     # in the backoff, still silent
    finally:
        answer_fault_line(pmac_server, "none")
        d.shutdown()
        thread.join(timeout=10)
    assert not thread.is_alive()


def test_the_idle_link_is_checked_about_once_a_second(trc_daemon, pmac_server):
    """The check that finds a lagging or refusing controller while nothing else is sent:
    TYPE and VERSION in turn, about once a second (each read of the state passes on such
    a controller)."""
    d, _ = trc_daemon
    wait_for(lambda: d.mode == "idle" and d.current is None, 5, "idle")
    count = pmac_server.line_count
    time.sleep(4.0)
    checks = [line for line in lines_since(pmac_server, count)
              if line in (b"TYPE", b"VERSION")]
    assert 2 <= len(checks) <= 6, checks              # 4 at 1 s; at most 1 at 10 s
    assert d.fault is None and d.mode == "idle"


class StampedPmacServer(PmacServer):
    """The simulator, noting when each line arrives."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)
        self.arrivals: list[tuple[float, bytes]] = []

    def _answer(self, line: bytes, line_start: float) -> None:
        self.arrivals.append((time.monotonic(), line))
        super()._answer(line, line_start)


def test_reconnect_attempts_back_off_doubling_up_to_the_longest_wait(sim_head, tmp_path):
    """Each attempt reopens the port and asks TYPE VERSION of a silent controller; the
    waits between them, as the simulator sees them, double from reconnect_initial_s up to
    reconnect_max_s. Lower bounds hold however loaded the machine (a wait only grows);
    upper bounds have 0.5 s to spare."""
    server = StampedPmacServer(sim_head, link_path=str(tmp_path / "ttyTRC"))
    server.start()
    timeout_s, first, longest = 0.1, 0.25, 1.0
    d, thread, _ = run_daemon({
        "motion": {"backend": "trc", "port": server.port, "timeout_s": timeout_s,
                   "retries": 0},
        "daemon": {"reconnect_initial_s": first, "reconnect_max_s": longest}})
    try:
        t0 = time.monotonic()
        assert answer_fault_line(server, "silent")["ok"]
        wait_for(lambda: d.fault is not None and d.fault.attempts >= 6, 20,
                 "six reconnect attempts")
        opens = [t for t, line in server.arrivals if t > t0 and line == b"TYPE VERSION"]
        # From one attempt's TYPE VERSION to the next: its timeout, then the wait.
        waits = [b - a - timeout_s for a, b in itertools.pairwise(opens)][:5]
        expected = [first, 2 * first, 4 * first, longest, longest]
        assert len(waits) == 5, opens
        for wait, want in zip(waits, expected, strict=True):
            assert want - 0.02 <= wait <= want + 0.5, (waits, expected)
    finally:
        d.shutdown()
        thread.join(timeout=10)
        server.stop()


def test_a_stop_the_moment_the_link_fails_keeps_the_head_from_homing(trc_daemon, pmac_server):
    """A stop that finds the link gone before the daemon has noticed: the recovery that
    follows must not clear it and re-home the head it finds reset."""
    d, _ = trc_daemon
    pmac_server.disconnect()
    reply = d.cmd_stop({})                             # the daemon has not looked yet
    assert reply["sent"] is False and reply["pending"] is True
    pmac_server.trigger_reset(banner=False)
    wait_for(lambda: d.fault is not None, 5, "the daemon noticed the lost link")
    count = pmac_server.line_count
    pmac_server.reconnect()
    wait_for(lambda: d.fault is None and d.mode == "idle", 10, "recovered")
    assert not any(b"HM" in line for line in lines_since(pmac_server, count))
    assert d.recovery_stats.rehoming_stopped == 1 and d.recovery_stats.rehomed == 0


def test_a_stop_refused_during_a_fault_is_kept_and_sent_first(trc_daemon, pmac_server):
    """A stop while the controller refuses everything (ERR013) is kept: the first command
    when it answers again, and the head it finds reset is not re-homed."""
    d, _ = trc_daemon
    head = pmac_server.head
    assert answer_fault_line(pmac_server, "err 13")["ok"]
    wait_for(lambda: d.fault is not None, 2, "a fault")
    pmac_server.trigger_reset(banner=False)            # meanwhile it power-cycles
    reply = d.cmd_stop({})
    assert reply["stopped"] is True and reply["sent"] is False and reply["pending"] is True
    count = pmac_server.line_count
    assert answer_fault_line(pmac_server, "none")["ok"]
    wait_for(lambda: d.fault is None and d.mode == "idle", 5, "recovered")
    commands = [line for line in lines_since(pmac_server, count) if sent_to_the_axes(line)]
    assert commands[0] == STOP_ALL, commands
    assert not any(b"HM" in line for line in commands), commands
    assert d.recovery_stats.rehoming_stopped == 1 and d.recovery_stats.rehomed == 0
    with head.lock:
        assert not any(a.homed or a.homing for a in head.by_name.values())


def manager_socket(path: str) -> socket.socket:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    sock.settimeout(0.05)
    return sock


def test_a_stalled_control_loop_stops_the_axes_and_starves_the_watchdog(tmp_path):
    address = str(tmp_path / "notify")
    with manager_socket(address) as sock:
        d, thread, endpoint = run_daemon({"daemon": {"stall_limit_s": 0.4}},
                                         notifier=Notifier(address, 400_000))
        pings: list[float] = []
        statuses: list[str] = []
        stop_listening = threading.Event()

        def listen() -> None:
            while not stop_listening.is_set():
                try:
                    message = sock.recv(4096).decode()
                except TimeoutError:
                    continue
                if message == "WATCHDOG=1":
                    pings.append(time.monotonic())
                elif message.startswith("STATUS="):
                    statuses.append(message)
        listener = threading.Thread(target=listen, daemon=True)
        listener.start()
        hung = {}

        def hanging_look(pan_deg: float) -> None:
            # A part of the loop that starts a long move and then hangs (say, a camera
            # driver that never returns).
            d.motion.set_speed({"pan": 10.0})
            d.motion.move({"pan": 80.0})
            hung["at"] = time.monotonic()
            time.sleep(2.5)
            hung["until"] = time.monotonic()
        d.explorer.look = hanging_look
        client = Client("sim", endpoint)
        try:
            with pytest.raises(CommandError, match="stalled"):
                client.call("fixate", {"azimuth_deg": 10.0, "elevation_deg": 0.0}, timeout_s=20)
            pan = d.motion.head.by_name["pan"]
            assert pan.vel == 0.0 and pan.actual / pan.spec.counts_per_deg < 15.0
            assert d.recovery_stats.stalls == 1
            starved = [t for t in pings if hung["at"] + 0.4 + 0.2 < t < hung["until"]]
            assert starved == []
            assert any(m.startswith("STATUS=stalled: control loop silent") for m in statuses)
            wait_for(lambda: d.stalled is None and len(pings) > 0
                     and pings[-1] > hung["until"], 5, "the watchdog fed again")
            assert client.call("status")["mode"] == "idle"
        finally:
            client.close()
            stop_listening.set()
            d.shutdown()
            thread.join(timeout=10)


def test_systemd_is_told_of_the_fault_each_failed_attempt_and_the_recovery(tmp_path,
                                                                           pmac_server):
    """STATUS= as ``systemctl status`` shows it: the fault, then each failed attempt to
    recover once, numbered in turn, then idle again."""
    address = str(tmp_path / "notify")
    statuses: list[str] = []
    with manager_socket(address) as sock:
        d, thread, _ = run_daemon({
            "motion": {"backend": "trc", "port": pmac_server.port, "timeout_s": 0.2},
            "daemon": {"reconnect_initial_s": 0.05, "reconnect_max_s": 0.2}},
            notifier=Notifier(address))
        stop_listening = threading.Event()

        def listen() -> None:
            while not stop_listening.is_set():
                try:
                    message = sock.recv(4096).decode()
                except TimeoutError:
                    continue
                statuses.extend(line for line in message.split("\n")
                                if line.startswith("STATUS="))
        listener = threading.Thread(target=listen, daemon=True)
        listener.start()
        try:
            assert answer_fault_line(pmac_server, "err 13")["ok"]
            wait_for(lambda: d.fault is not None and d.fault.attempts >= 3, 5,
                     "attempts to recover that fail")
            assert answer_fault_line(pmac_server, "none")["ok"]
            wait_for(lambda: d.fault is None and d.mode == "idle", 5, "recovered")
            time.sleep(0.3)
        finally:
            stop_listening.set()
            listener.join(timeout=2)
            d.shutdown()
            thread.join(timeout=10)
    first = next(i for i, s in enumerate(statuses) if s.startswith("STATUS=fault:"))
    last = max(i for i, s in enumerate(statuses) if s.startswith("STATUS=fault:"))
    reason = "the controller refuses every request: ERR013 motor not activated"
    assert statuses[first] == f"STATUS=fault: {reason}; recovering", statuses
    attempts = statuses[first + 1:last + 1]
    assert len(attempts) >= 3 and attempts == [
        f"STATUS=fault: {reason}; recovering (attempt {n})"
        for n in range(2, len(attempts) + 2)], statuses
    assert statuses[last + 1].startswith("STATUS=idle: head 'sim' serving on"), statuses


def test_a_thread_that_dies_leaves_no_axis_moving():
    d, thread, endpoint = run_daemon({})
    head = d.motion.head
    started = threading.Event()
    try:
        def crash() -> None:
            d.motion.set_speed({"tilt": 5.0})
            d.motion.move({"tilt": 40.0})          # 8 s away
            # Only once the move is under way: a stop before it starts would prove nothing.
            wait_for(lambda: true_deg(head, "tilt") > 0.3, 5, "tilt under way")
            started.set()
            raise RuntimeError("a bug in some part of the daemon")
        worker = threading.Thread(target=crash, name="some-part")
        worker.start()
        worker.join(timeout=10)
        assert started.is_set()
        wait_for(lambda: not moving(head, "tilt"), 2, "tilt stopped")
        time.sleep(0.5)
        assert not moving(head, "tilt") and true_deg(head, "tilt") < 2.0
    finally:
        d.shutdown()
        thread.join(timeout=10)


def test_sigint_stops_the_axes_and_exits_0_within_2_s(tmp_path):
    config = tmp_path / "headd.toml"
    config.write_text(f'[zenoh]\nlisten = ["tcp/127.0.0.1:{free_port()}"]\n'
                      '[daemon]\nexplore_on_start = false\n')
    proc = subprocess.Popen([sys.executable, "-m", "headd", "run", "--config", str(config)],
                            cwd=ROOT, stderr=subprocess.PIPE, text=True)
    try:
        assert "serving" in until_serving(proc)[-1]
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 0
        assert time.monotonic() - t0 < 2.0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize("args,words", [(["--minutes", "0"], "--minutes 0"),
                                        (["--corrupt-rate", "-0.1"], "--corrupt-rate -0.1")])
def test_soak_bench_refuses_bad_arguments_before_starting(args, words):
    result = subprocess.run([sys.executable, "-m", "headd", "bench", "soak", *args],
                            capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert result.returncode == 2 and words in result.stderr and result.stdout == ""
