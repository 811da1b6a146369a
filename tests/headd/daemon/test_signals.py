"""Signals to ``headd run`` in a subprocess: those that ask it to end stop the axes and
exit 0 as SIGTERM does, those that mean nothing to it are logged and ignored, and a burst
of SIGTERMs still ends in exit code 0. The axes are watched on the simulator behind the
real trc driver's pty; STOPPING=1 on a real AF_UNIX datagram socket."""

from __future__ import annotations

import os
import random
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from headd.bus import Client
from tests.conftest import free_port, until_serving

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))


@contextmanager
def headd_run(config: Path, notify: str | None = None) -> Iterator[subprocess.Popen[str]]:
    """``headd run`` until it says it serves; killed on the way out if still running."""
    env = {**os.environ, **({"NOTIFY_SOCKET": notify} if notify else {})}
    proc = subprocess.Popen([sys.executable, "-m", "headd", "run", "--config", str(config)],
                            cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    try:
        lines = until_serving(proc)
        assert lines and "serving" in lines[-1], "".join(lines) + proc.stderr.read()
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def datagrams(sock: socket.socket) -> list[str]:
    out = []
    while True:
        try:
            out.append(sock.recv(4096).decode())
        except (TimeoutError, BlockingIOError):
            return out


@pytest.mark.parametrize("sig", [signal.SIGHUP, signal.SIGQUIT, signal.SIGXCPU,
                                 signal.SIGPWR])
def test_a_signal_that_asks_to_end_stops_the_axes_like_sigterm(sig, pmac_server, tmp_path):
    config = tmp_path / "headd.toml"
    config.write_text(f'[motion]\nbackend = "trc"\nport = "{pmac_server.port}"\n'
                      f'[zenoh]\nlisten = ["tcp/127.0.0.1:{free_port()}"]\n')
    address = str(tmp_path / "notify")
    pan = pmac_server.head.by_name["pan"]
    cpd = pan.spec.counts_per_deg
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as manager:
        manager.bind(address)
        manager.settimeout(0.2)
        with headd_run(config, address) as proc:
            # A long move is under way on the head: 80 deg at 10 deg/s.
            with pmac_server.head.lock:
                pmac_server.head.update()
                pan.jog_speed = 10.0 * cpd / 1e3
                pan.jog_to(80.0 * cpd, pan.spec.motor)
            time.sleep(0.3)
            lines_before = pmac_server.line_count
            t0 = time.monotonic()
            proc.send_signal(sig)
            code = proc.wait(timeout=10)
            took = time.monotonic() - t0
            stderr = proc.stderr.read()
        messages = datagrams(manager)
    assert code == 0, stderr
    assert took < 2.0
    assert any(m.startswith("STOPPING=1") for m in messages), messages
    assert f"{signal.Signals(sig).name}: stopping the axes" in stderr
    assert pmac_server.line_count > lines_before       # the stop went out after the signal
    time.sleep(0.1)
    with pmac_server.head.lock:
        pmac_server.head.update()
        assert not pan.moving
        assert pan.actual / cpd < 20.0                 # stopped where it was, not at 80


def test_signals_that_mean_nothing_to_headd_are_logged_and_ignored(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    config = tmp_path / "headd.toml"
    config.write_text(f'[zenoh]\nlisten = ["{endpoint}"]\n[cameras]\nbackend = "none"\n')
    ignored = [signal.SIGUSR1, signal.SIGUSR2, signal.SIGALRM, signal.SIGVTALRM,
               signal.SIGPROF, signal.SIGIO, signal.SIGXFSZ, signal.SIGRTMIN + 3]
    with headd_run(config) as proc:
        for sig in ignored:
            proc.send_signal(sig)
            time.sleep(0.05)
        time.sleep(0.3)
        assert proc.poll() is None, proc.stderr.read()
        client = Client("sim", endpoint)
        try:
            assert client.call("status")["mode"] == "idle"     # still serving
        finally:
            client.close()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
        stderr = proc.stderr.read()
    for name in ("SIGUSR1", "SIGUSR2", "SIGALRM", "SIGRTMIN+3"):
        assert f"{name} ignored" in stderr, stderr


def _process_state(pid: int) -> str:
    """The state letter of /proc/<pid>/stat: "T" is stopped (by a signal)."""
    with open(f"/proc/{pid}/stat") as stat:
        return stat.read().rsplit(")", 1)[1].split()[0]


def test_a_terminal_stop_does_not_suspend_the_daemon(tmp_path):
    """Ctrl-Z (SIGTSTP) used to suspend headd run: its axes kept moving with nothing
    supervising them, its heartbeat and commands frozen."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    config = tmp_path / "headd.toml"
    config.write_text(f'[zenoh]\nlisten = ["{endpoint}"]\n[cameras]\nbackend = "none"\n')
    with headd_run(config) as proc:
        try:
            for sig in (signal.SIGTSTP, signal.SIGTTIN, signal.SIGTTOU):
                proc.send_signal(sig)
                time.sleep(0.2)
                assert _process_state(proc.pid) != "T", f"{sig.name} suspended headd run"
            client = Client("sim", endpoint)
            try:
                assert client.call("status")["mode"] == "idle"
            finally:
                client.close()
        finally:
            proc.send_signal(signal.SIGCONT)       # a suspended one must still end
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
        stderr = proc.stderr.read()
    assert "SIGTSTP ignored" in stderr, stderr


def test_a_burst_of_sigterms_still_exits_0(tmp_path):
    """A SIGTERM that arrives while the interpreter finalises, when Python has put back
    the default handler, used to end the exit by the signal (-15)."""
    config = tmp_path / "headd.toml"
    config.write_text(f'[zenoh]\nlisten = ["tcp/127.0.0.1:{free_port()}"]\n'
                      '[cameras]\nbackend = "none"\n')
    rng = random.Random(0)
    codes = []
    for _ in range(3):
        with headd_run(config) as proc:
            t0 = time.monotonic()
            for _ in range(50):
                if proc.poll() is not None:          # reaped: its pid is not ours any more
                    break
                proc.send_signal(signal.SIGTERM)
                time.sleep(rng.uniform(0.005, 0.010))
            codes.append(proc.wait(timeout=10))
            assert time.monotonic() - t0 < 3.0
    assert codes == [0, 0, 0]


def test_a_sigterm_during_a_move_ends_the_move_at_once_not_when_it_arrives(pmac_server,
                                                                             tmp_path):
    """The tests above signal an idle daemon (the head moved behind its back), so a
    shutdown that let a running move job go on to its end before the axes were stopped
    passed them. Here the daemon's own move runs: it ends at the signal."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    config = tmp_path / "headd.toml"
    config.write_text(f'[motion]\nbackend = "trc"\nport = "{pmac_server.port}"\n'
                      f'[zenoh]\nlisten = ["{endpoint}"]\n[cameras]\nbackend = "none"\n'
                      '[daemon]\nexplore_on_start = false\n')
    pan = pmac_server.head.by_name["pan"]
    with headd_run(config) as proc:
        client = Client("sim", endpoint)
        try:
            # 80 deg at a tenth of pan's 90 deg/s: about 9 s to arrive.
            client.call("move", {"axes": {"pan": 80.0}, "speed": 0.1, "wait": False})
            time.sleep(0.5)
            proc.send_signal(signal.SIGTERM)
            t0 = time.monotonic()
            try:
                code = proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                code = None
            took = time.monotonic() - t0
        finally:
            client.close()
        with pmac_server.head.lock:
            pmac_server.head.update()
            at_exit, moving = pan.actual / pan.spec.counts_per_deg, pan.moving
        stderr = "" if code is None else proc.stderr.read()
    assert code == 0, f"exit {code} after {took:.1f} s: {stderr}"
    assert took < 3.0                                  # measured: 0.2-0.3 s
    assert not moving, f"pan still moving at {at_exit:.1f} deg after the exit"
    assert 0.5 < at_exit < 20.0                        # it had started; stopped short of 80
