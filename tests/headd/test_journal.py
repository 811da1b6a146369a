"""The journal: what ``headd run`` says on stderr, one line for each thing the head does,
at syslog priorities (``<N>``) when stderr is the journal's, and nothing while idle.

The daemons here are real ``headd run`` processes whose stderr is a pipe the test made and
named in ``JOURNAL_STREAM`` (device:inode), as systemd names the journal's stream: the
test reads what journald would. One session on the in-process simulator
(``motion.backend = "sim"``, whose cameras an exploration needs) does what issue 32 asks
of a session: homes, explores, fixates for a user, recovers from a controller reset sent
on its ``[sim] faults`` socket and shuts down; another, on the TRC driver over the
test's simulated controller on a pty (a UniSight base, which fixates by aiming: no
cameras), journals the same fault as that driver sees it, beside refused and anonymous
commands.
"""

from __future__ import annotations

import json
import logging
import os
import re
import select
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from headd.bus import Client
from headd.bus.messages import sender_attachment, sender_of
from headd.journal import JournalFormatter, TerminalFormatter, connected_to_journal
from tests.conftest import ROOT, free_port, until_serving
from tests.headd.daemon.test_misbehaving_controller import Simulator

PRIORITY_LINE = re.compile(r"^<[0-7]>\S")
# Every periodic thing the idle daemon does (the state at daemon.state_rate_hz = 10, the
# link check each LINK_CHECK_S = 1 s, the supervisor's 0.1 s ticks) runs at least ten
# times in this window: a line per any of them would show in it.
IDLE_WINDOW_S = 10.0


class JournalReader:
    """The read end of a pipe that a daemon's stderr is, named as systemd names the
    journal's stream; its lines as they come."""

    def __init__(self) -> None:
        self.read_fd, self.write_fd = os.pipe()
        st = os.fstat(self.write_fd)
        self.journal_stream = f"{st.st_dev}:{st.st_ino}"
        self.lines: list[str] = []
        self.ended = False                 # the daemon closed its end: it exited
        self._partial = b""

    def read(self, timeout_s: float) -> list[str]:
        """The lines that came within ``timeout_s`` (all of them, waiting no longer once
        nothing more comes for 0.2 s after ``timeout_s``)."""
        deadline = time.monotonic() + timeout_s
        new: list[str] = []
        while True:
            left = deadline - time.monotonic()
            ready, _, _ = select.select([self.read_fd], [], [], max(left, 0.0))
            if not ready:
                return new
            data = os.read(self.read_fd, 65536)
            if not data:
                self.ended = True
                return new
            *complete, self._partial = (self._partial + data).split(b"\n")
            for raw in complete:
                new.append(raw.decode())
                self.lines.append(raw.decode())

    def until(self, words: str, timeout_s: float) -> list[str]:
        """Read until a line holds ``words``; the lines read."""
        deadline = time.monotonic() + timeout_s
        got: list[str] = []
        while not any(words in line for line in got):
            assert time.monotonic() < deadline and not self.ended, \
                f"no line with {words!r} in:\n" + "\n".join(self.lines)
            got += self.read(0.2)
        return got

    def close(self) -> None:
        for fd in (self.read_fd, self.write_fd):
            if fd >= 0:
                os.close(fd)
        self.read_fd = self.write_fd = -1


@contextmanager
def journal_daemon(config: Path) -> Iterator[tuple[subprocess.Popen, JournalReader]]:
    """``headd run --config CONFIG`` with its stderr the journal's (as systemd runs it)."""
    journal = JournalReader()
    env = {**os.environ, "JOURNAL_STREAM": journal.journal_stream}
    proc = subprocess.Popen([sys.executable, "-m", "headd", "run", "--config", str(config)],
                            cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                            stderr=journal.write_fd)
    os.close(journal.write_fd)          # the daemon's now: its end is the pipe's end
    journal.write_fd = -1               # (a number the next fd opened may take)
    try:
        yield proc, journal
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        journal.close()


def shut_down(proc: subprocess.Popen, journal: JournalReader) -> list[str]:
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=20) == 0, "\n".join(journal.lines)
    return journal.read(2.0)


def logins(tmp_path: Path) -> tuple[Path, Path]:
    users = tmp_path / "users"
    users.write_text("alice:alices-secret\n")
    password = tmp_path / "alice.password"
    password.write_text("alices-secret\n")
    return users, password


def one(lines: list[str], pattern: str) -> str:
    """The one line that matches ``pattern`` (a regular expression)."""
    found = [line for line in lines if re.search(pattern, line)]
    assert len(found) == 1, f"{pattern!r}: {found}\n" + "\n".join(lines)
    return found[0]


# ---- a real headd run, as journald reads it -----------------------------------------------
def test_a_session_on_the_simulator_journals_homing_exploration_fixate_fault_and_shutdown(
        tmp_path):
    """One ``headd run`` on the in-process simulator does all five: it homes, explores on
    start, takes a fixate from alice, is quiet while idle, recovers from a controller reset
    sent on its ``[sim] faults`` socket, and shuts down on SIGTERM."""
    users, password = logins(tmp_path)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with tempfile.TemporaryDirectory(prefix="headd-") as short:   # a path sun_path takes
        faults = Path(short) / "faults"
        config = tmp_path / "headd.toml"
        config.write_text(f'[zenoh]\nlisten = ["{endpoint}"]\nusers_file = "{users}"\n'
                          '[daemon]\nazimuth = [-20.0, 20.0]\n'
                          # homing's and the moves' waits leapt over; the idle window's not
                          f'[sim]\ntime = "fast"\nfaults = "{faults}"\n')
        with journal_daemon(config) as (proc, journal):
            # (Within pytest's 120 s a test: a daemon that never says it fails, not hangs.)
            journal.until("exploration (job 1)", 60)          # explored on start
            client = Client("sim", endpoint, user="alice", password="alices-secret")
            try:
                reply = client.call("fixate", {"azimuth_deg": 3.0, "elevation_deg": 0.0},
                                    timeout_s=30)
                journal.until("fixate", 10)
                idle = journal.read(IDLE_WINDOW_S)
                reset = fault_command(faults, "reset")        # the controller loses its homing
                journal.until("recovered from", 60)
                after = client.call("status", timeout_s=10)
            finally:
                client.close()
            ended = shut_down(proc, journal)
        assert not faults.exists()                          # gone with the simulator
    lines = journal.lines
    assert lines and all(PRIORITY_LINE.match(line) for line in lines), lines
    assert idle == [], idle                                 # quiet at steady state
    homing = r"^<6>homing pan, tilt, left_vergence, right_vergence$"
    assert len([line for line in lines if re.match(homing, line)]) == 2    # start, recovery
    assert len([line for line in lines if re.match(r"^<6>homed in \d+\.\d\d s$", line)]) == 2
    assert re.match(homing, lines[0]), lines
    started = one(lines, r"^<6>exploring azimuth -20\.\.20 deg, elevation 0\.\.0 deg: \d views$")
    views = [line for line in lines if re.match(r"^<6>view \d/\d \(pan -?\d+\.\d deg\)", line)]
    points = [line for line in lines if re.match(r"^<6>point at -?\d+\.\d/-?\d+\.\d deg: "
                                                  r"\d+ mm$", line)]
    ends = one(lines, r"^<6>exploration \(job 1\) explored: \d+ points in \d+ views in ")
    explored = int(re.search(r"explored: (\d+) points", ends).group(1))
    planned = int(re.search(r": (\d) views$", started).group(1))
    assert len(views) == planned >= 2 and explored >= 1
    assert len(points) == explored
    line = one(lines, r"^<6>fixate ")
    assert re.fullmatch(r'<6>fixate \{"azimuth_deg":3\.0,"elevation_deg":0\.0\} from user '
                        r"'alice' \(session [0-9a-f]{8}\): done: \d+ mm at -?\d+\.\d/-?\d+\.\d "
                        r"deg \(\d+\.\d\d s\)", line), line
    point = reply["point"]                                  # what the line says was measured
    assert f"done: {point['z_mm']:.0f} mm at {point['azimuth_deg']:.1f}/" in line, (line, point)
    assert one(lines, r"^<6>head 'sim' serving on ")
    # The fault, from the fixate on: asked for, found, stopped, re-homed, recovered.
    assert reset == {"ok": True, "fault": "reset", "active": [], "resets": 1}, reset
    fault = [
        rf"<4>simulator: fault command 'reset' on {re.escape(str(faults))}",
        r"<3>fault: the controller lost its homing \(was it reset\?\); stopping the axes "
        r"and recovering",
        homing[1:-1], r"<6>homed in \d+\.\d\d s",
        r"<4>recovered from 'the controller lost its homing \(was it reset\?\)' in "
        r"\d+\.\d\d s"]
    since_fixate = lines[lines.index(line) + 1:]
    assert len(since_fixate) == len(fault) + len(ended), "\n".join(since_fixate)
    for got, pattern in zip(since_fixate, fault, strict=False):
        assert re.fullmatch(pattern, got), (pattern, got)
    assert after["mode"] == "idle" and all(a["homed"] for a in after["axes"].values()), after
    assert ended[:2] == ["<6>SIGTERM: stopping the axes and shutting down",
                         "<6>shutting down: stopping the axes, then closing"], ended
    assert re.fullmatch(r"<6>stopped after \d+ s: \d+ depth points, 1 recoveries", ended[-1])


def fault_command(path: Path, line: str) -> dict:
    """The simulator's answer to one fault command on its [sim] faults socket."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as client:
        client.settimeout(10)
        client.connect(str(path))
        client.sendall(line.encode() + b"\n")
        return json.loads(client.makefile("rb").readline())


def test_a_fault_and_its_recovery_are_journalled_with_the_commands_and_their_senders(
        tmp_path):
    users, password = logins(tmp_path)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    config = tmp_path / "headd.toml"
    link = tmp_path / "ttyTRC"
    config.write_text('[head]\nname = "base"\nshape = "unisight"\n'
                      f'[motion]\nbackend = "trc"\nport = "{link}"\ntimeout_s = 0.2\n'
                      '[cameras]\nbackend = "none"\n'
                      f'[zenoh]\nlisten = ["{endpoint}"]\nusers_file = "{users}"\n'
                      '[daemon]\nexplore_on_start = false\nreconnect_initial_s = 0.05\n'
                      'reconnect_max_s = 0.5\n')
    sim = Simulator(str(link))      # the BiSight's controller: the base's pan and tilt on it
    try:
        with journal_daemon(config) as (proc, journal):
            journal.until("serving on", 60)
            idle = journal.read(IDLE_WINDOW_S)
            client = Client("base", endpoint, user="alice", password="alices-secret")
            try:
                client.call("fixate", {"azimuth_deg": 10.0, "elevation_deg": 5.0},
                            timeout_s=30)
                client.call("status")              # asked all the time: only with -v
                sim.fault("reset")                 # the controller loses its homing
                journal.until("recovered from", 60)
                with pytest.raises(Exception, match="outside its soft limits"):
                    client.call("move", {"axes": {"pan": 500}}, timeout_s=10)
                journal.until("move", 10)
            finally:
                client.close()
            anonymous = subprocess.run([sys.executable, "-c", ANONYMOUS_STOP, endpoint],
                                       capture_output=True, text=True, timeout=30, cwd=ROOT)
            assert anonymous.returncode == 0, anonymous.stderr
            journal.until("stop", 10)
            ended = shut_down(proc, journal)
    finally:
        sim.close()
    assert idle == [], idle                                 # quiet at steady state
    session = r"\(session [0-9a-f]{8}\)"
    expected = [
        r"<6>homing pan, tilt", r"<6>homed in \d+\.\d\d s",
        rf"<6>head 'base' serving on {endpoint}",
        r'<6>fixate \{"azimuth_deg":10\.0,"elevation_deg":5\.0\} from user '
        rf"'alice' {session}: done \(\d+\.\d\d s\)",
        r"<3>fault: the controller lost its homing \(was it reset\?\); stopping the axes "
        r"and recovering",
        r"<6>homing pan, tilt", r"<6>homed in \d+\.\d\d s",
        r"<4>recovered from 'the controller lost its homing \(was it reset\?\)' in "
        r"\d+\.\d\d s",
        rf'<6>move \{{"axes":\{{"pan":500\}}\}} from user \'alice\' {session}: pan 500 deg '
        r"is outside its soft limits \[-90, 90\] deg \(\d+\.\d\d s\)",
        r"<6>stop from anonymous: done \(\d+\.\d\d s\)",
        r"<6>SIGTERM: stopping the axes and shutting down",
        r"<6>shutting down: stopping the axes, then closing",
        r"<6>stopped after \d+ s: 0 depth points, 1 recoveries"]
    lines = journal.lines
    assert len(lines) == len(expected), "\n".join(lines)
    for line, pattern in zip(lines, expected, strict=True):
        assert re.fullmatch(pattern, line), (pattern, line)
    assert ended == lines[-3:]


ANONYMOUS_STOP = """
import json, sys, zenoh
from headd.bus.session import BusSettings, open_session
s = open_session(BusSettings(mode="client", connect=(sys.argv[1],), user="alice",
                             password="alices-secret"))
replies = list(s.get("headd/base/cmd/stop", payload=b"{}", timeout=10))
assert replies and replies[0].ok is not None, replies
s.close()
"""


def test_headd_run_on_a_terminal_says_headd_and_no_priority_and_with_v_more(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    config = tmp_path / "headd.toml"
    config.write_text(f'[zenoh]\nlisten = ["{endpoint}"]\n'
                      '[daemon]\nexplore_on_start = false\n[cameras]\nbackend = "none"\n')
    proc = subprocess.Popen([sys.executable, "-m", "headd", "-v", "run", "--config",
                             str(config)], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True,
                            env={k: v for k, v in os.environ.items() if k != "JOURNAL_STREAM"})
    try:
        lines = [line.rstrip("\n") for line in until_serving(proc)]
        client = Client("sim", endpoint)
        try:
            client.call("status")
        finally:
            client.close()
        time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=20) == 0
        lines += proc.stderr.read().splitlines()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert lines[0] == "headd: homing pan, tilt, left_vergence, right_vergence", lines
    assert all(line.startswith("headd: ") for line in lines), lines
    assert re.fullmatch(r"headd: debug: headd\.bus\.service: status from session [0-9a-f]{8}: "
                        r"done \(\d+\.\d\d s\)", one(lines, "status from")), lines


# ---- the pieces ------------------------------------------------------------------------------
def test_the_journal_is_known_by_its_stream_not_by_the_variable_alone(tmp_path):
    read_fd, write_fd = os.pipe()
    try:
        st = os.fstat(write_fd)
        with os.fdopen(os.dup(write_fd), "w") as stream:
            assert connected_to_journal(stream, {"JOURNAL_STREAM": f"{st.st_dev}:{st.st_ino}"})
            # Set by systemd for the service, inherited by what it started with another
            # stderr (a pipe to a file): not the journal.
            assert not connected_to_journal(stream, {"JOURNAL_STREAM": f"{st.st_dev}:1"})
            assert not connected_to_journal(stream, {"JOURNAL_STREAM": "garbage"})
            assert not connected_to_journal(stream, {})
    finally:
        os.close(read_fd)
        os.close(write_fd)


def _record(level: int, message: str, exc_info=None) -> logging.LogRecord:
    return logging.LogRecord("headd.daemon.core", level, __file__, 1, message, (), exc_info)


def test_every_line_of_a_record_carries_its_priority():
    try:
        raise RuntimeError("a bug")
    except RuntimeError:
        record = _record(logging.ERROR, "the daemon failed", sys.exc_info())
    lines = JournalFormatter().format(record).splitlines()
    assert len(lines) > 3 and all(line.startswith("<3>") for line in lines), lines
    assert lines[0] == "<3>the daemon failed" and lines[-1] == "<3>RuntimeError: a bug"
    levels = {logging.CRITICAL: "<2>", logging.ERROR: "<3>", logging.WARNING: "<4>",
              logging.INFO: "<6>", logging.DEBUG: "<7>"}
    for level, prefix in levels.items():
        assert JournalFormatter().format(_record(level, "x")).startswith(prefix)
    assert JournalFormatter().format(_record(logging.DEBUG, "x")) == "<7>headd.daemon.core: x"
    assert TerminalFormatter().format(_record(logging.WARNING, "x")) == "headd: warning: x"
    assert TerminalFormatter().format(_record(logging.INFO, "x")) == "headd: x"


@pytest.mark.parametrize(("attachment", "said"), [
    (sender_attachment("alice", "1a2b3c4d5e6f"), "user 'alice' (session 1a2b3c4d)"),
    (sender_attachment("", "1a2b3c4d5e6f"), "session 1a2b3c4d"),
    (None, "anonymous"),
    (b"\x00\x01 not json", "anonymous"),
    (json.dumps({"user": "mallory"}).encode(), "anonymous"),      # not headd's sender
])
def test_who_sent_a_command_is_said_from_its_attachment(attachment, said):
    assert sender_of(attachment) == said


def test_a_daemon_that_cannot_start_says_why_at_the_journals_priority_err(tmp_path):
    """Its last line, the failure, is an error in the journal too (it once had no
    priority: journald filed it at info, beside the daemon's ordinary lines)."""
    config = tmp_path / "head.toml"
    config.write_text('[motion]\nbackend = "trc"\nport = "/dev/headd-no-such-port"\n'
                      f'[zenoh]\nlisten = ["tcp/127.0.0.1:{free_port()}"]\n')
    journal = JournalReader()
    try:
        env = {**os.environ, "JOURNAL_STREAM": journal.journal_stream}
        proc = subprocess.run([sys.executable, "-m", "headd", "run", "--config", str(config)],
                              cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                              stderr=journal.write_fd, timeout=60)
        os.close(journal.write_fd)
        journal.write_fd = -1
        lines = journal.read(5.0)
    finally:
        journal.close()
    assert proc.returncode != 0
    assert lines and lines[-1].startswith("<3>headd run: "), lines


def test_a_stderr_nobody_reads_never_holds_up_the_daemon(tmp_path):
    """The daemon's lines go through a queue of their own: with stderr a pipe that is never
    read (it fills at 64 KiB), a thousand refused commands (a line each) are all answered,
    and so is the status after them. Written from the threads that answered them, the
    lines once blocked those threads for good once the pipe was full."""
    from headd.bus.messages import CommandError

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    config = tmp_path / "head.toml"
    config.write_text(f'[zenoh]\nlisten = ["{endpoint}"]\n'
                      '[daemon]\nexplore_on_start = false\n[cameras]\nbackend = "none"\n')
    unread, write_end = os.pipe()
    proc = subprocess.Popen([sys.executable, "-m", "headd", "run", "--config", str(config)],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=write_end)
    os.close(write_end)
    try:
        client = _client_once_up(endpoint, proc)
        try:
            refused = 0
            for _ in range(1000):
                try:
                    client.call("move", {"axes": {"pan": "far"}}, timeout_s=10)
                except CommandError:
                    refused += 1
            assert refused == 1000
            assert client.call("status", timeout_s=10)["mode"] == "idle"
        finally:
            client.close()
    finally:
        proc.kill()
        proc.wait(timeout=10)
        os.close(unread)


def _client_once_up(endpoint: str, proc: subprocess.Popen) -> Client:
    """A client of the daemon once it is homed and idle (its stderr cannot say so)."""
    from headd.bus.session import BusError

    deadline = time.monotonic() + 60
    while True:
        assert proc.poll() is None, "headd run ended"
        try:
            client = Client("sim", endpoint)
        except BusError:                     # not up yet
            client = None
        if client is not None:
            if client.call("status", timeout_s=5)["mode"] == "idle":
                return client
            client.close()
        assert time.monotonic() < deadline, "the daemon was not idle within 60 s"
        time.sleep(0.2)
