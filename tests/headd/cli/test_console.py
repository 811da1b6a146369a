"""``headd console``: a person types raw commands to the TRC controller's port and sees the
raw replies with the dialect's reading of each, both directions logged; run as a user
would, on a terminal (a pty), against ``headd sim`` in a lab's altered dialect."""

from __future__ import annotations

import os
import pty
import re
import select
import signal
import subprocess
import sys
import time

import pytest

from headd.cli.console import reply_reading, visible
from headd.drivers.dialect import builtin_dialect
from headd.drivers.pmac import Identify, Query
from tests.conftest import ROOT, altered_dialect_text, default_sigint, headd
from tests.headd.cli.test_sim import _headd_sim

STAMP = r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{6}[+-]\d\d:\d\d"


def test_control_characters_are_shown_by_name():
    assert visible(b"0\r\x06") == "0<CR><ACK>"
    assert visible(b"\x07ERR003\r") == "<BEL>ERR003<CR>"
    assert visible(b"\x18\x00\x7f\xfe ok") == "<CAN><NUL><DEL><xFE> ok"


def test_each_answer_is_read_beside_the_query_it_answers():
    d = builtin_dialect()
    asked = [Query(1, "position"), Query(2, "status"), Identify("type")]
    assert reply_reading(d, asked, b"-12\r880000000401\rPMAC1\r\x06") == (
        "motor 1 position = -12 counts; motor 2 status = 880000000401 (activated, "
        "amplifier_enabled, home_complete, in_position); type = PMAC1")
    assert reply_reading(d, asked[:1], b"PMAC1\r\x06") == (
        "motor 1 position = 'PMAC1', which is not a number")
    assert reply_reading(d, asked, b"0\r\x06") == "accepted, 1 answers, the line asks 3: ['0']"
    assert reply_reading(d, [], b"\x07ERR012\r") == (
        "error 12: motor open loop (killed) (FaultError)")
    assert reply_reading(d, [], b"0\r\x85\x06").startswith("not a reply in this dialect")


def _read_until(fd: int, pattern: str, seen: list[str], within_s: float = 10.0) -> str:
    """What the terminal shows until ``pattern`` (a regex) is in it."""
    deadline = time.monotonic() + within_s
    while not re.search(pattern, seen[0]):
        left = deadline - time.monotonic()
        assert left > 0, f"{pattern!r} not shown within {within_s} s: {seen[0]!r}"
        ready, _, _ = select.select([fd], [], [], left)
        if ready:
            try:
                seen[0] += os.read(fd, 4096).decode("utf-8", "replace")
            except OSError:          # the console has gone: its side of the pty closed
                break
    return seen[0]


def _drain(fd: int, seen: list[str], within_s: float = 5.0) -> None:
    """The rest of what the terminal shows, until the program's side of it has closed."""
    deadline = time.monotonic() + within_s
    while time.monotonic() < deadline:
        ready, _, _ = select.select([fd], [], [], 0.1)
        if ready:
            try:
                data = os.read(fd, 4096)
            except OSError:
                return
            if not data:
                return
            seen[0] += data.decode("utf-8", "replace")


def test_a_typed_command_and_its_reply_against_headd_sim_on_a_pty(tmp_path):
    lab = tmp_path / "lab.toml"
    lab.write_text(altered_dialect_text(), encoding="utf-8")
    log = tmp_path / "console.log"
    with _headd_sim("--dialect", str(lab), "--no-line-emulation") as (info, _):
        config = tmp_path / "head.toml"
        config.write_text(f'[motion]\nbackend = "trc"\nport = "{info["serial"]}"\n'
                          f'dialect = "{lab}"\n', encoding="utf-8")
        master, slave = pty.openpty()
        proc = subprocess.Popen([sys.executable, "-m", "headd", "console", "--config",
                                 str(config), "--log", str(log)], stdin=slave, stdout=slave,
                                stderr=slave, cwd=ROOT, env={**os.environ, "TERM": "dumb"},
                                preexec_fn=default_sigint)
        os.close(slave)
        seen = [""]
        try:
            _read_until(master, r"trc> ", seen)
            os.write(master, b"#1P\r")
            _read_until(master, r"<< 0<CR><ACK> +motor 1 position = 0 counts", seen)
            os.write(master, b"#1K\r")            # the lab's kill is KILL: K is unknown
            _read_until(master, r"<< <STX>ERROR 003<CR> +error 3: unknown command", seen)
            os.write(master, b"quit\r")
            assert proc.wait(timeout=10) == 0
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            os.close(master)
    assert f"{lab}" in seen[0] and f"Log: {log}" in seen[0]
    lines = log.read_text(encoding="utf-8").splitlines()
    assert lines[0].startswith(f"# headd console on {info['serial']}")
    assert re.fullmatch(rf"{STAMP} TX #1P<CR> +Query\(motor=1, what='position'\)", lines[1])
    assert re.fullmatch(rf"{STAMP} RX 0<CR><ACK> +motor 1 position = 0 counts", lines[2])
    assert re.fullmatch(rf"{STAMP} TX #1K<CR> +not in the dialect: .*", lines[3])
    assert re.fullmatch(rf"{STAMP} RX <STX>ERROR 003<CR> +error 3: .*", lines[4])
    assert len(lines) == 5                   # quit was not sent


def test_ctrl_c_at_the_prompt_ends_it_cleanly(pmac_server, tmp_path):
    config = tmp_path / "head.toml"
    config.write_text(f'[motion]\nbackend = "trc"\nport = "{pmac_server.port}"\n',
                      encoding="utf-8")
    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "headd", "console", "--config", str(config),
                             "--log", str(tmp_path / "c.log")], stdin=slave, stdout=slave,
                            stderr=slave, cwd=ROOT, env={**os.environ, "TERM": "dumb"},
                            preexec_fn=default_sigint)
    os.close(slave)
    seen = [""]
    try:
        _read_until(master, r"trc> ", seen)
        # What Ctrl-C sends the foreground; again if it came before input() was waiting
        # (CPython's readline then waits on: a person's Ctrl-C comes later than that).
        for _ in range(20):
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=0.5)
                break
            except subprocess.TimeoutExpired:
                continue
        assert proc.returncode == 130
        _drain(master, seen)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        os.close(master)
    assert "Traceback" not in seen[0] and pmac_server.line_count == 0


def test_nothing_is_sent_but_what_is_typed_and_the_end_of_input_ends_it(pmac_server, tmp_path):
    config = tmp_path / "head.toml"
    config.write_text(f'[motion]\nbackend = "trc"\nport = "{pmac_server.port}"\n',
                      encoding="utf-8")
    result = subprocess.run([sys.executable, "-m", "headd", "console", "--config", str(config),
                             "--log", str(tmp_path / "c.log")], input="\n  \n#2P\n",
                            capture_output=True, text=True, timeout=30, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    assert list(pmac_server.lines) == [b"#2P"]
    assert "motor 2 position = 0 counts" in result.stdout


def test_it_says_at_start_and_in_its_help_that_raw_lines_bypass_the_soft_limits(
        pmac_server, tmp_path):
    """As they do: a jog typed beyond pan's soft limit (90 deg) takes it there."""
    config = tmp_path / "head.toml"
    config.write_text(f'[motion]\nbackend = "trc"\nport = "{pmac_server.port}"\n',
                      encoding="utf-8")
    pan = pmac_server.head.by_name["pan"]
    counts = int(92 * pan.spec.counts_per_deg)
    result = subprocess.run([sys.executable, "-m", "headd", "console", "--config", str(config),
                             "--log", str(tmp_path / "c.log")], input=f"#1J={counts}\n",
                            capture_output=True, text=True, timeout=30, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    assert "a raw line bypasses the soft limits" in result.stdout.splitlines()[1]
    with pmac_server.head.lock:
        assert pan.target - pan.offset == counts       # sent as typed, unchecked
    help_text = headd("console", "--help").stdout
    assert "Nothing typed is checked: a raw line bypasses the soft limits" in " ".join(
        help_text.split())


@pytest.mark.parametrize("motion,words,code", [
    ('backend = "trc"\nport = "{missing}"', ["cannot open the motion port {missing}",
                                             "motion.port of"], 1),
    ('backend = "sim"', ['motion.backend = "sim": the console talks to the TRC controller'], 2),
])
def test_a_port_it_cannot_use_is_said_in_one_line(tmp_path, motion, words, code):
    missing = str(tmp_path / "ttyNONE")
    config = tmp_path / "head.toml"
    config.write_text("[motion]\n" + motion.format(missing=missing) + "\n", encoding="utf-8")
    result = headd("console", "--config", str(config), "--log", str(tmp_path / "c.log"))
    assert result.returncode == code
    assert not (tmp_path / "c.log").exists()           # no empty log of a session never had
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("headd console: ")
    for word in words:
        assert word.format(missing=missing) in lines[0]
