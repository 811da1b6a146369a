"""The PMAC dialect's one grammar (headd/drivers/pmac.py): what the driver builds parses
back to what it built, and a line is accepted or refused as the controller does."""

from __future__ import annotations

import pytest

from headd.drivers import pmac
from headd.drivers.model import KIEL
from headd.drivers.pmac import Home, Identify, IVariable, JogBy, JogStop, JogTo, Kill, Query, Reset
from headd.sim.clock import SimClock
from headd.sim.mechanics import SimHead
from headd.sim.pmac_server import PmacServer


@pytest.mark.parametrize("line,commands", [
    (pmac.jog_absolute(3, 1234.5), [JogTo(3, 1234.5)]),
    (pmac.jog_absolute(4, -20000), [JogTo(4, -20000.0)]),
    (pmac.jog_absolute(1, 5.5556e-6), [JogTo(1, 5.5556e-6)]),
    (pmac.jog_stop(2), [JogStop(2)]),
    (pmac.kill(4), [Kill(4)]),
    (pmac.home(1), [Home(1)]),
    (pmac.query_position(2), [Query(2, pmac.POSITION)]),
    (pmac.query_velocity(3), [Query(3, pmac.VELOCITY)]),
    (pmac.query_status(4), [Query(4, pmac.STATUS_QUERY)]),
    (pmac.ivar(2, pmac.IVAR_JOG_SPEED), [IVariable(222)]),
    (pmac.set_ivar(3, pmac.IVAR_JOG_ACCEL, 0.0125), [IVariable(319, 0.0125)]),
    (pmac.state_query([1, 2]), [Query(1, "P"), Query(2, "P"), Query(1, "V"), Query(2, "V"),
                                Query(1, "?"), Query(2, "?")]),
    (" ".join(pmac.IDENTIFY), [Identify("TYPE"), Identify("VERSION")]),
    (pmac.RESET, [Reset()]),
    # As the driver joins one command per axis into one line.
    (" ".join(pmac.jog_absolute(m, 100.0 * m) for m in (1, 2, 3, 4)),
     [JogTo(m, 100.0 * m) for m in (1, 2, 3, 4)]),
    (" ".join(pmac.set_ivar(m, pmac.IVAR_JOG_SPEED, 1.5) for m in (1, 2)),
     [IVariable(122, 1.5), IVariable(222, 1.5)]),
])
def test_what_the_builders_make_parses_back_to_what_they_built(line, commands):
    assert pmac.parse_line(line) == commands
    assert pmac.parse_line(line.encode("ascii")) == commands


@pytest.mark.parametrize("line,commands", [
    ("", []), ("  \t ", []),
    ("#2j=5 hm k p v ?", [JogTo(2, 5.0), Home(2), Kill(2), Query(2, "P"), Query(2, "V"),
                          Query(2, "?")]),
    ("J:-1.5 J/", [JogBy(1, -1.5), JogStop(1)]),        # motor 1 until one is addressed
    ("#3J=.5#4J=+7.", [JogTo(3, 0.5), JogTo(4, 7.0)]),
    ("i0122=2 I5", [IVariable(122, 2.0), IVariable(5)]),
    ("type version VERSIONP", [Identify("TYPE"), Identify("VERSION"), Identify("VERSION"),
                               Query(1, "P")]),
    ("$$$#1P", [Reset(), Query(1, "P")]),
    ("#9HM", [Home(9)]),          # a motor that is not there is the controller's to refuse
])
def test_lines_the_controller_accepts(line, commands):
    assert pmac.parse_line(line) == commands


@pytest.mark.parametrize("line,code", [
    (b"#1P\x01", pmac.ERR_ILLEGAL_CHARACTER), (b"#1P;", pmac.ERR_ILLEGAL_CHARACTER),
    (b"\xff", pmac.ERR_ILLEGAL_CHARACTER), (b"#1P\r", pmac.ERR_ILLEGAL_CHARACTER),
    (b"#1J=5 junk", pmac.ERR_UNKNOWN_COMMAND), (b"#1J=", pmac.ERR_UNKNOWN_COMMAND),
    (b"#1J=1e3", pmac.ERR_UNKNOWN_COMMAND), (b"#1 J = 5", pmac.ERR_UNKNOWN_COMMAND),
    (b"#", pmac.ERR_UNKNOWN_COMMAND), (b"$$", pmac.ERR_UNKNOWN_COMMAND),
    (b"I", pmac.ERR_UNKNOWN_COMMAND), (b"typo", pmac.ERR_UNKNOWN_COMMAND),
    (b"#-1P", pmac.ERR_UNKNOWN_COMMAND), (b"I122==5", pmac.ERR_UNKNOWN_COMMAND),
])
def test_lines_the_controller_refuses_whole(line, code):
    with pytest.raises(pmac.LineRefused) as refused:
        pmac.parse_line(line)
    assert refused.value.code == code
    assert f"ERR{code:03d}" in str(refused.value)


def test_the_simulator_answers_by_the_grammar():
    """A refused line executes nothing of itself, even its valid first command."""
    head = SimHead(KIEL, SimClock())
    server = PmacServer(head)
    assert server.execute(b"#1HM junk") == pmac.error_reply(pmac.ERR_UNKNOWN_COMMAND)
    assert server.execute(b"#1HM\x01") == pmac.error_reply(pmac.ERR_ILLEGAL_CHARACTER)
    assert not head.axes[1].homing
    assert server.execute(b"#1HM #2P") == b"0\r" + pmac.ACK
    assert head.axes[1].homing and not head.axes[2].homing
