"""``headd jog`` driven through a real pseudo-terminal (TERM=xterm, 30x110) against the
daemon on the simulator over Zenoh loopback: the arrow keys step the head, ``q`` stops it
and exits 0, Ctrl-C stops it too, and a daemon that shuts down or stops publishing is
noticed, said and ended with exit 1, the head left still; every way out gives the
terminal back as it found it."""

from __future__ import annotations

import curses
import fcntl
import os
import signal
import struct
import subprocess
import sys
import termios
import threading
import time
from collections.abc import Iterator

import pytest

from headd.bus import Client
from headd.cli.options import daemon_endpoint
from headd.config import ConfigError, load_config, parse_config
from headd.daemon import Daemon
from tests.conftest import (
    ROOT,
    default_sigint,
    free_port,
    headd,
    motion_daemon,
    until_serving,
)

ROWS, COLS = 30, 110
TERM = "xterm"


@pytest.fixture(scope="module")
def daemon() -> Iterator[tuple[Daemon, str]]:
    with motion_daemon() as running:
        yield running


def key(name: str) -> bytes:
    """What the terminal sends for a key in the keypad mode curses asks for (terminfo)."""
    value = curses.tigetstr(name)
    assert value, name
    return value


class Jog:
    """``headd jog ARGS`` on the slave side of a pty; what it writes, read from the master."""

    def __init__(self, *args: str, rows: int = ROWS, cols: int = COLS) -> None:
        self.master, self.slave = os.openpty()
        fcntl.ioctl(self.slave, termios.TIOCSWINSZ, struct.pack("HHHH", rows, cols, 0, 0))
        curses.setupterm(TERM, self.slave)
        self.modes = termios.tcgetattr(self.slave)
        self.output = b""
        self._lock = threading.Lock()
        self.proc = subprocess.Popen([sys.executable, "-m", "headd", "jog", *args], cwd=ROOT,
                                     stdin=self.slave, stdout=self.slave, stderr=self.slave,
                                     env={**os.environ, "TERM": TERM}, start_new_session=True,
                                     preexec_fn=default_sigint)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        while True:
            try:
                chunk = os.read(self.master, 4096)
            except OSError:               # the slave side closed
                return
            if not chunk:
                return
            with self._lock:
                self.output += chunk

    def seen(self, text: bytes) -> bool:
        with self._lock:
            return text in self.output

    def wait_for(self, text: bytes, within_s: float = 20.0) -> None:
        deadline = time.monotonic() + within_s
        while not self.seen(text):
            assert self.proc.poll() is None, self.output[-2000:]
            assert time.monotonic() < deadline, f"no {text!r} in {self.output[-2000:]!r}"
            time.sleep(0.02)

    def press(self, *keys: bytes) -> None:
        for k in keys:
            os.write(self.master, k)
            time.sleep(0.05)

    def wait(self, within_s: float = 15.0) -> int:
        return self.proc.wait(timeout=within_s)

    def terminal_given_back(self) -> bool:
        """The tty's modes as before, the alternate screen left and the cursor shown
        again after the screen's last drawing."""
        with self._lock:
            tail = self.output[self.output.rfind(key("smcup")):]
        return (termios.tcgetattr(self.slave) == self.modes and key("rmcup") in tail
                and key("cnorm") in tail)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)
        os.close(self.slave)
        self._reader.join(timeout=5)
        os.close(self.master)


@pytest.fixture
def jog_process() -> Iterator[list[Jog]]:
    started: list[Jog] = []
    yield started
    for jog in started:
        jog.close()


def status(endpoint: str) -> dict:
    client = Client("sim", endpoint)
    try:
        return client.call("status")
    finally:
        client.close()


def axes(endpoint: str) -> dict:
    return status(endpoint)["axes"]


def wait_until(predicate, within_s: float = 15.0, what: str = "") -> None:
    deadline = time.monotonic() + within_s
    while not predicate():
        assert time.monotonic() < deadline, what
        time.sleep(0.02)


def test_arrow_keys_step_the_head_and_q_stops_it_and_exits_0(daemon, jog_process):
    d, endpoint = daemon
    before = axes(endpoint)
    pan0, tilt0 = before["pan"]["position_deg"], before["tilt"]["position_deg"]
    jog = Jog("--connect", endpoint, "--step", "2", "--speed", "0.05")
    jog_process.append(jog)
    jog.wait_for(b"headd jog: head 'sim'")
    # Two steps right (the second pressed while the first runs), one up.
    jog.press(key("kcuf1"), key("kcuf1"), key("kcuu1"))

    def stepped() -> bool:
        now = axes(endpoint)
        return (abs(now["pan"]["position_deg"] - (pan0 + 4.0)) < 0.05 and now["pan"]["in_position"]
                and abs(now["tilt"]["position_deg"] - (tilt0 + 2.0)) < 0.05)
    wait_until(stepped, what="pan did not go two steps right and tilt one up")
    # A long step (10 deg at 4.5 deg/s), then q while it runs.
    jog.press(b"+", b"+", b"+", key("kcub1"))
    wait_until(lambda: d.mode.value == "moving", what="the step did not start")
    jog.press(b"q")
    assert jog.wait() == 0
    assert jog.seen(b"headd jog: stop: stopped (was moving)")
    wait_until(lambda: d.mode.value == "idle" and axes(endpoint)["pan"]["in_position"])
    assert axes(endpoint)["pan"]["position_deg"] > pan0 + 4.0 - 9.0   # stopped short
    assert jog.terminal_given_back()


def test_a_stop_typed_after_steps_is_not_queued_behind_them(daemon, jog_process):
    """Issue 28 (defect 1, jog): twenty steps and a stop typed at once (as a held key and
    a space read in one go): the stop is acted on first, and none of the steps before it
    is sent (on main the first was sent as a move, then the stop)."""
    d, endpoint = daemon
    jog = Jog("--connect", endpoint, "--step", "1", "--speed", "0.05")
    jog_process.append(jog)
    jog.wait_for(b"headd jog: head 'sim'")
    wait_until(lambda: d.mode.value == "idle")
    pan = d.motion.head.by_name["pan"]
    target = pan.target
    os.write(jog.master, key("kcuf1") * 20 + b" ")
    jog.wait_for(b"stop: stopped (was idle)")
    time.sleep(0.3)
    assert pan.target == target and d.mode.value == "idle"     # no step sent
    jog.press(b"q")
    assert jog.wait() == 0


def test_a_quit_typed_before_a_stop_in_one_go_still_quits(daemon, jog_process):
    """``q`` then a space read at once: jog quits (with its stop), exit 0; acting only
    from the last stop on lost the quit and jog went on."""
    d, endpoint = daemon
    jog = Jog("--connect", endpoint, "--step", "1", "--speed", "0.05")
    jog_process.append(jog)
    jog.wait_for(b"headd jog: head 'sim'")
    os.write(jog.master, b"q ")
    assert jog.wait() == 0
    assert jog.seen(b"headd jog: stop: stopped")
    assert jog.terminal_given_back()


def test_ctrl_c_stops_the_head_and_gives_the_terminal_back(daemon, jog_process):
    d, endpoint = daemon
    pan0 = axes(endpoint)["pan"]["position_deg"]
    jog = Jog("--connect", endpoint, "--step", "10", "--speed", "0.05")
    jog_process.append(jog)
    jog.wait_for(b"headd jog: head 'sim'")
    jog.press(key("kcuf1") if pan0 < 0 else key("kcub1"))
    wait_until(lambda: d.mode.value == "moving", what="the step did not start")
    jog.proc.send_signal(signal.SIGINT)          # what Ctrl-C sends
    assert jog.wait() == 130
    wait_until(lambda: d.mode.value == "idle" and axes(endpoint)["pan"]["in_position"])
    assert abs(axes(endpoint)["pan"]["position_deg"] - pan0) < 9.0     # stopped short
    assert jog.terminal_given_back()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP],
                         ids=lambda s: signal.Signals(s).name)
def test_sigterm_and_sighup_stop_the_head_in_a_small_terminal_that_shows_the_stop_key(
        daemon, jog_process, sig):
    """An 80x24 terminal shows the stop and quit keys (its line was cut before them); a
    SIGTERM or SIGHUP mid-step stops the head, says so and exits 128 + the signal."""
    d, endpoint = daemon
    pan0 = axes(endpoint)["pan"]["position_deg"]
    jog = Jog("--connect", endpoint, "--step", "10", "--speed", "0.05", rows=24, cols=80)
    jog_process.append(jog)
    jog.wait_for(b"headd jog: head 'sim'")
    assert jog.seen(b"space: stop") and jog.seen(b"q: quit")
    jog.press(key("kcuf1") if pan0 < 0 else key("kcub1"))
    wait_until(lambda: d.mode.value == "moving", what="the step did not start")
    jog.proc.send_signal(sig)
    assert jog.wait() == 128 + sig, jog.output[-600:]
    said = b"interrupted by " + signal.Signals(sig).name.encode()
    wait_until(lambda: jog.seen(said), within_s=5, what="the signal not said")
    assert jog.seen(b"headd jog: stop: stopped"), jog.output[-600:]
    wait_until(lambda: d.mode.value == "idle" and axes(endpoint)["pan"]["in_position"])
    assert abs(axes(endpoint)["pan"]["position_deg"] - pan0) < 9.0     # stopped short
    assert jog.terminal_given_back()


def test_a_daemon_that_shuts_down_is_noticed_and_the_head_left_still(jog_process):
    with motion_daemon() as (d, endpoint):
        jog = Jog("--connect", endpoint, "--step", "10", "--speed", "0.05")
        jog_process.append(jog)
        jog.wait_for(b"headd jog: head 'sim'")
        jog.press(key("kcuf1"))
        wait_until(lambda: d.mode.value == "moving", what="the step did not start")
    assert jog.wait() == 1
    assert jog.seen(b"headd jog: lost the daemon 'sim' at " + endpoint.encode()
                    + b": its liveliness token went")
    assert jog.terminal_given_back()
    head = d.motion.head
    head.update()
    assert not any(axis.moving for axis in head.axes.values())
    assert head.by_name["pan"].actual < 9.0 * 200           # short of its 10 deg step


def test_a_daemon_that_stops_publishing_is_lost_and_its_head_ends_the_bounded_step(
        tmp_path, jog_process):
    """A daemon whose process is stopped (SIGSTOP): its token stays, its state stops. Jog
    says so, sends a stop and ends; the head, meanwhile, ends its one step and holds."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    config = tmp_path / "head.toml"
    config.write_text(f'[zenoh]\nlisten = ["{endpoint}"]\n[daemon]\nexplore_on_start = '
                      'false\n[cameras]\nbackend = "none"\n')
    run = subprocess.Popen([sys.executable, "-m", "headd", "run", "--config", str(config)],
                           cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                           text=True)
    try:
        assert "serving on" in until_serving(run)[-1]
        pan0 = axes(endpoint)["pan"]["position_deg"]
        jog = Jog("--config", str(config), "--step", "10", "--speed", "0.05")
        jog_process.append(jog)
        jog.wait_for(b"headd jog: head 'sim'")
        jog.press(key("kcuf1"))
        wait_until(lambda: status(endpoint)["mode"] == "moving", what="the step did not start")
        run.send_signal(signal.SIGSTOP)
        try:
            assert jog.wait() == 1
        finally:
            run.send_signal(signal.SIGCONT)
        assert jog.seen(b"headd jog: lost the daemon 'sim' at " + endpoint.encode()
                        + b": no state from it for ")
        assert jog.terminal_given_back()
        pan = {}
        wait_until(lambda: pan.update(axes(endpoint)["pan"]) or pan["in_position"])
        assert pan0 < pan["position_deg"] <= pan0 + 10.0 + 0.01
    finally:
        run.terminate()
        run.wait(timeout=10)


@pytest.mark.parametrize("zenoh,endpoint", [
    ({"listen": ["tcp/0.0.0.0:7500"]}, "tcp/127.0.0.1:7500"),
    ({"listen": ["tcp/[::]:7500", "tcp/127.0.0.1:1"]}, "tcp/[::1]:7500"),
    ({"listen": ["tcp/192.168.1.5:7500"]}, "tcp/192.168.1.5:7500"),
    ({"listen": [], "connect": ["tcp/10.0.0.2:7447"]}, "tcp/10.0.0.2:7447"),
])
def test_config_gives_where_a_client_reaches_the_daemon(zenoh, endpoint):
    assert daemon_endpoint(parse_config({"zenoh": zenoh})) == endpoint


def test_a_config_without_endpoints_or_a_terminal_is_one_line(tmp_path):
    config = tmp_path / "head.toml"
    config.write_text("[zenoh]\nlisten = []\n")
    with pytest.raises(ConfigError, match="no zenoh.listen or zenoh.connect endpoint"):
        daemon_endpoint(load_config(config))
    result = headd("jog", "--config", str(config))     # stdin and stdout are pipes here
    assert result.returncode == 1
    assert result.stderr == "headd jog: needs a terminal (its standard input and output)\n"
    bad = headd("jog", "--speed", "2")
    assert bad.returncode == 2 and "--speed 2 must be in (0, 1]" in bad.stderr
