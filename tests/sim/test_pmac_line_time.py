"""The simulated controller's line time (sim/pmac_server.py): a reply's last byte is
written when the line would have carried it, counted from the command line's first byte,
whatever time the serving thread itself lost (a late wake-up while another thread holds
the GIL, the execution): that is the simulator's, not the line's. On a simulated clock,
so nothing here depends on the machine's speed."""

from __future__ import annotations

import pytest

import headd.sim.pmac_server as pmac_server
from headd.drivers.clock import WALL_CLOCK
from headd.drivers.model import KIEL
from headd.sim.mechanics import SimHead
from headd.sim.pmac_server import PmacServer

BAUD = 38400


class FakeTime:
    """``time`` as the server uses it, on a clock that moves only when slept on."""

    def __init__(self) -> None:
        self.now = 0.0

    def monotonic(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += max(0.0, seconds)


def answered_at(monkeypatch, lost_s: float) -> tuple[float, bytes]:
    """When the server writes its reply to ``#3PV?`` (23 bytes, 6 ms at 38400 baud) whose
    first byte came at 0, its execution (or its thread's wake-up) taking ``lost_s``."""
    fake = FakeTime()
    monkeypatch.setattr(pmac_server, "time", fake)
    server = PmacServer(SimHead(KIEL, WALL_CLOCK), baudrate=BAUD)
    written: list[tuple[float, bytes]] = []
    monkeypatch.setattr(server, "_write", lambda data: written.append((fake.now, data)))
    execute = server.execute

    def slow_execute(line: bytes) -> bytes:
        fake.now += lost_s
        return execute(line)

    monkeypatch.setattr(server, "execute", slow_execute)
    server._answer(b"#3PV?", 0.0)
    ((t, reply),) = written
    return t, reply


def wire_s(nbytes: int) -> float:
    return nbytes * 10.0 / BAUD


def test_the_reply_ends_when_the_line_would_have_carried_it(monkeypatch):
    """3 ms lost in the server: the reply still ends at the request's and the reply's wire
    time from the line's first byte (on main it came 3 ms later)."""
    t, reply = answered_at(monkeypatch, 0.003)
    assert len(reply) == 23 and reply.endswith(b"\x06")
    assert t == pytest.approx(wire_s(len(b"#3PV?\r")) + wire_s(len(reply)), abs=1e-9)


def test_time_lost_beyond_the_replys_wire_time_is_not_made_up_for(monkeypatch):
    """More lost than the reply's wire time: it is written once executed, not before; 0.1
    s lost (a suspended process): still written at once, its 6 ms not made up for."""
    received = wire_s(len(b"#3PV?\r"))
    for lost_s in (0.01, 0.1):
        t, _ = answered_at(monkeypatch, lost_s)
        assert t == pytest.approx(received + lost_s, abs=1e-9)
