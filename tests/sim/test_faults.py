"""The simulators' fault commands: the one parser, and what each does to the line, seen
by a plain serial client on the PMAC simulator's pty (and on the Modbus drives)."""

from __future__ import annotations

import os
import threading
import time

import pytest
import serial

from headd.sim.faults import FaultCommand, answer_fault_line, parse_fault_command
from headd.sim.pmac_server import BEYOND_COUNTS, PmacServer
from tests.conftest import raw_reply


@pytest.mark.parametrize("line,command", [
    ("err 3", FaultCommand("err", 3.0)), ("ERR ERR013\n", FaultCommand("err", 13.0)),
    ("  beyond ", FaultCommand("beyond")), ("stale", FaultCommand("stale")),
    ("drop 0.25", FaultCommand("drop", 0.25)), ("corrupt 1", FaultCommand("corrupt", 1.0)),
    ("silent", FaultCommand("silent")), ("disconnect 1.5", FaultCommand("disconnect", 1.5)),
    ("reset", FaultCommand("reset")), ("none", FaultCommand("none")),
    ("status", FaultCommand("status")), ("", None), ("   \n", None),
])
def test_fault_commands_parse(line, command):
    assert parse_fault_command(line) == command


@pytest.mark.parametrize("line,words", [
    ("explode", ["unknown fault command 'explode'", "err, beyond, stale"]),
    ("err", ["err takes one argument, CODE", "err 13"]),
    ("err x", ["err x", "1..999"]), ("err 0", ["1..999"]), ("err 1000", ["1..999"]),
    ("drop 1.5", ["drop 1.5", "[0, 1]"]), ("drop -0.1", ["drop -0.1", "[0, 1]"]),
    ("corrupt nan", ["corrupt nan", "[0, 1]"]),
    ("drop", ["drop takes one argument, P"]), ("disconnect 0", ["(0, 3600]"]),
    ("disconnect -1", ["disconnect -1"]), ("beyond 3", ["beyond takes no argument", "'3'"]),
    ("none now", ["none takes no argument"]),
])
def test_a_bad_fault_line_gets_one_clear_error(pmac_server, line, words):
    answer = answer_fault_line(pmac_server, line)
    assert answer is not None and answer["ok"] is False and "\n" not in answer["error"]
    for word in words:
        assert word in answer["error"]
    assert pmac_server.faults.active() == []             # and nothing was set


@pytest.fixture
def port(pmac_server: PmacServer):
    with serial.Serial(pmac_server.port, 115200, timeout=0.02) as client:
        yield client


def _until(condition, what: str, within_s: float = 5.0) -> None:
    deadline = time.monotonic() + within_s
    while not condition():
        assert time.monotonic() < deadline, what
        time.sleep(0.02)


def _ask(server: PmacServer, line: str) -> dict:
    answer = answer_fault_line(server, line)
    assert answer is not None and answer["ok"] is True, answer
    return answer


def test_err_refuses_every_line_and_does_nothing(pmac_server, port, dialect):
    assert _ask(pmac_server, "err 13") == {"ok": True, "fault": "err 13", "active": ["err 13"],
                                           "lines": 0, "connected": True}
    for line in (b"#1P", b"TYPE", b"#1J=1000", b"#1J/"):
        assert raw_reply(port, line) == dialect.error_reply(13)
    time.sleep(0.1)
    assert pmac_server.head.by_name["pan"].target == pmac_server.head.by_name["pan"].actual
    assert _ask(pmac_server, "none")["active"] == []
    assert raw_reply(port, b"#1P") == b"0\r\x06"


def test_beyond_reports_impossible_positions_only(pmac_server, port, dialect):
    _ask(pmac_server, "beyond")
    assert raw_reply(port, b"#1P#4P") == dialect.reply([f"{BEYOND_COUNTS}"] * 2)
    assert raw_reply(port, b"#1V") == b"0.0000\r\x06"           # the rest is as it is
    _ask(pmac_server, "none")
    assert raw_reply(port, b"#1P") == b"0\r\x06"


def test_stale_answers_each_line_with_the_previous_lines_reply(pmac_server, port):
    assert raw_reply(port, b"TYPE").startswith(b"PMAC1")
    _ask(pmac_server, "stale")
    assert raw_reply(port, b"#1P").startswith(b"PMAC1")         # TYPE's reply
    assert raw_reply(port, b"#1J=400") == b"0\r\x06"              # #1P's
    assert raw_reply(port, b"#1?") == b"\x06"                     # the jog's; it moves
    _ask(pmac_server, "none")
    _until(lambda: raw_reply(port, b"#1P") == b"400\r\x06", "#1P reads 400")


def test_silent_answers_nothing_but_still_acts(pmac_server, port):
    _ask(pmac_server, "silent")
    port.write(b"#1J=200\r")
    time.sleep(0.3)
    assert port.read(100) == b""
    _ask(pmac_server, "none")
    assert raw_reply(port, b"#1P") == b"200\r\x06"


def test_drop_and_corrupt_take_a_fraction_of_the_replies(pmac_server, port):
    _ask(pmac_server, "drop 1")
    port.write(b"#1P\r")
    time.sleep(0.1)
    assert port.read(100) == b""
    answer = _ask(pmac_server, "corrupt 1")
    assert answer["active"] == ["drop 1", "corrupt 1"]
    _ask(pmac_server, "drop 0")
    reply = raw_reply(port, b"TYPE VERSION")
    assert sum(b >= 0x80 for b in reply) == 1
    _ask(pmac_server, "none")
    assert pmac_server.faults.drop_rate == pmac_server.faults.corrupt_rate == 0.0


def _ptys_up_to(path: str) -> list[int]:
    """Ptys opened, as any program on the machine may open one, until one has the number
    of ``path`` (closed: Linux gives out the lowest free number) or, someone else having
    taken it, a higher one: their fds, master and slave, to close."""
    number = int(path.rsplit("/", 1)[1])
    fds: list[int] = []
    for _ in range(256):
        master, slave = os.openpty()
        fds += [master, slave]
        if int(os.ttyname(slave).rsplit("/", 1)[1]) >= number:
            break
    return fds


def test_disconnect_pulls_the_cable_until_none_plugs_it_back(pmac_server):
    """Pulled, the port is gone however long a client takes to open it: also once another
    program has the pty's freed number (the link once led to it, and a client opened
    that program's terminal)."""
    pty = pmac_server.path
    assert _ask(pmac_server, "disconnect 600")["connected"] is False
    others = _ptys_up_to(pty)
    try:
        with pytest.raises(serial.SerialException):
            serial.Serial(pmac_server.port, 115200)
    finally:
        for fd in others:
            os.close(fd)
    assert _ask(pmac_server, "none")["connected"] is True            # at once
    with serial.Serial(pmac_server.port, 115200, timeout=0.02) as client:
        assert raw_reply(client, b"#1P") == b"0\r\x06"


def test_disconnect_seconds_plugs_it_back_after_that_long(pmac_server):
    pulled = time.monotonic()
    assert _ask(pmac_server, "disconnect 0.5")["connected"] is False
    _until(lambda: _ask(pmac_server, "status")["connected"], "plugged back", within_s=10.0)
    assert time.monotonic() - pulled >= 0.5                         # that long
    assert _ask(pmac_server, "status")["injected"]["disconnects"] == 1
    with serial.Serial(pmac_server.port, 115200, timeout=0.02) as client:
        assert raw_reply(client, b"#1P") == b"0\r\x06"


def test_reset_loses_the_homing_and_status_shows_the_lines_and_axes(pmac_server, port):
    raw_reply(port, b"#1HM")
    _until(lambda: _ask(pmac_server, "status")["axes"]["pan"]["homed"], "pan homed")
    _ask(pmac_server, "reset")
    status = _ask(pmac_server, "status")
    assert status["axes"]["pan"]["homed"] is False and status["injected"]["resets"] == 1
    assert status["last_lines"][-1] == [status["lines"], "#1HM"]


def test_the_modbus_drives_take_disconnect_reset_and_none_and_refuse_the_rest(modbus_server,
                                                                              modbus):
    from headd.drivers.errors import HeadTimeoutError, is_link_error

    answer = answer_fault_line(modbus_server, "stale")
    assert answer["ok"] is False and "not simulated by the Modbus drives" in answer["error"]
    assert "disconnect SECONDS, reset, none, status" in answer["error"]
    modbus.activate()
    _ask(modbus_server, "disconnect 5")
    with pytest.raises(HeadTimeoutError, match="gateway answered Modbus exception 11") as err:
        modbus.read_state()
    assert is_link_error(err.value)
    _ask(modbus_server, "none")
    modbus.home()
    assert all(s.homed for s in modbus.wait_homed(timeout_s=10).values())
    _ask(modbus_server, "reset")
    assert not any(s.homed for s in modbus.read_state().values())


def test_a_cable_plugged_back_is_connected_only_once_its_link_leads_to_it(pmac_server,
                                                                            monkeypatch):
    """The status says connected only once the link is there: it said so as soon as the
    new pty was open, before the link was made, and a client told the cable was back
    found no link (CI's test_disconnect_seconds_plugs_it_back_after_that_long). The link's
    making slowed here to show it."""
    link = pmac_server.link_path
    assert link
    _ask(pmac_server, "disconnect 30")
    replace = os.replace

    def slow_replace(src, dst) -> None:
        time.sleep(0.3)
        replace(src, dst)
    monkeypatch.setattr(os, "replace", slow_replace)
    plugging = threading.Thread(target=pmac_server.reconnect)
    plugging.start()
    seen_connected = []
    while plugging.is_alive() or not seen_connected:
        if _ask(pmac_server, "status")["connected"]:
            seen_connected.append(os.path.exists(link))
        plugging.join(timeout=0.01)
    assert all(seen_connected), seen_connected
