"""sd_notify on a real AF_UNIX datagram socket: the Notifier, and ``headd run`` under it."""

from __future__ import annotations

import itertools
import os
import signal
import socket
import subprocess
import sys
import time
import uuid

import pytest

from headd.systemd import Notifier
from tests.conftest import free_port

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def manager_socket(address: str) -> socket.socket:
    """What systemd listens on: a datagram socket at ``address`` ('@' = abstract)."""
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind("\0" + address[1:] if address.startswith("@") else address)
    sock.settimeout(0.2)
    return sock


def receive(sock: socket.socket) -> str | None:
    try:
        return sock.recv(4096).decode()
    except TimeoutError:
        return None


@pytest.mark.parametrize("abstract", [False, True])
def test_notifier_sends_each_message_as_one_datagram(tmp_path, abstract):
    address = f"@headd-test-{uuid.uuid4().hex}" if abstract else str(tmp_path / "notify")
    with manager_socket(address) as sock:
        notifier = Notifier.from_environment({"NOTIFY_SOCKET": address,
                                              "WATCHDOG_USEC": "2000000"})
        assert notifier.watchdog_interval_s == pytest.approx(0.9)   # half, less a margin
        assert notifier.ready("idle: serving")
        assert receive(sock) == "READY=1\nSTATUS=idle: serving"
        notifier.status("two\nlines")           # a newline would forge an assignment
        assert receive(sock) == "STATUS=two lines"
        notifier.watchdog()
        assert receive(sock) == "WATCHDOG=1"
        notifier.stopping("bye")
        assert receive(sock) == "STOPPING=1\nSTATUS=bye"
        notifier.close()
        notifier.close()


def test_notifier_without_a_manager_does_nothing_and_a_gone_one_is_no_error(tmp_path):
    assert not Notifier.from_environment({}).ready("x")
    gone = Notifier(str(tmp_path / "nobody"))
    assert not gone.watchdog() and not gone.watchdog()
    assert Notifier.from_environment({"NOTIFY_SOCKET": "/x", "WATCHDOG_USEC": "2000000",
                                      "WATCHDOG_PID": "1"}).watchdog_interval_s is None


def test_headd_run_notifies_ready_feeds_the_watchdog_and_stops_on_sigterm(tmp_path):
    address = str(tmp_path / "notify")
    config = tmp_path / "headd.toml"
    # Exploring from the start: the watchdog must keep coming while a job runs.
    config.write_text(f'[zenoh]\nlisten = ["tcp/127.0.0.1:{free_port()}"]\n'
                      '[daemon]\nazimuth = [-40.0, 40.0]\n')
    env = {**os.environ, "NOTIFY_SOCKET": address, "WATCHDOG_USEC": "2000000"}
    with manager_socket(address) as sock:
        proc = subprocess.Popen([sys.executable, "-m", "headd", "run", "--config", str(config)],
                                cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        try:
            messages: list[tuple[float, str]] = []
            deadline = time.monotonic() + 90
            while not any("READY=1" in m for _, m in messages):
                assert time.monotonic() < deadline and proc.poll() is None, messages
                if (m := receive(sock)) is not None:
                    messages.append((time.monotonic(), m))
            ready_at = time.monotonic()
            while time.monotonic() < ready_at + 5.0:
                if (m := receive(sock)) is not None:
                    messages.append((time.monotonic(), m))
            pings = [t for t, m in messages if m == "WATCHDOG=1" and t >= ready_at - 1.0]
            gaps = [b - a for a, b in itertools.pairwise(pings)]
            # At least every second (half of WATCHDOG_USEC), with slack for a loaded machine.
            assert len(pings) >= 5 and max(gaps) <= 1.15, gaps
            statuses = [m for _, m in messages if m.startswith("STATUS=") or "\nSTATUS=" in m]
            assert any("idle" in m or "exploring" in m for m in statuses), statuses
            t0 = time.monotonic()
            proc.send_signal(signal.SIGTERM)
            code = proc.wait(timeout=10)
            took = time.monotonic() - t0
            tail = []
            while (m := receive(sock)) is not None:
                tail.append(m)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert code == 0, proc.stderr.read()
    assert took < 2.0
    assert any(m.startswith("STOPPING=1") for m in tail), tail


def test_a_status_carrying_flood_bytes_is_sent_as_one_short_printable_line(tmp_path):
    address = str(tmp_path / "notify")
    with manager_socket(address) as sock:
        notifier = Notifier(address)
        flood = "fault: garbled reply " + "\x07ERR\r\n\x00\x1b[2J\ufffd" * 100_000
        assert notifier.status(flood)
        message = sock.recv(1 << 20).decode()
        assert message.startswith("STATUS=fault: garbled reply ") and message.endswith("...")
        assert message.isprintable() and len(message) <= len("STATUS=") + 300
        # ... and the notifier goes on: the next message is sent too.
        assert notifier.ready("idle")
        assert receive(sock) == "READY=1\nSTATUS=idle"
        notifier.close()


def test_a_failure_after_a_success_is_logged_again(tmp_path, caplog):
    address = str(tmp_path / "notify")
    notifier = Notifier(address)
    assert not notifier.watchdog() and not notifier.watchdog()      # no manager yet
    with manager_socket(address) as sock:
        assert notifier.watchdog() and receive(sock) == "WATCHDOG=1"
    os.unlink(address)                                              # the manager goes
    caplog.clear()
    assert not notifier.watchdog()
    assert "cannot notify the service manager" in caplog.text
    notifier.close()
