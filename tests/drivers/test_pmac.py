"""The PMAC dialect's one grammar (headd/drivers/pmac.py, the table drivers/pmac.toml): the
built-in table writes and reads exactly what the driver did before the dialect became a
table; what a dialect writes parses back to what it wrote; a line is accepted or refused
as the controller does."""

from __future__ import annotations

import pytest

from headd.drivers import pmac
from headd.drivers.dialect import builtin_dialect, parse_dialect
from headd.drivers.errors import ProtocolError
from headd.drivers.model import KIEL
from headd.drivers.pmac import (
    JOG_ACCEL,
    JOG_SPEED,
    POSITION,
    STATUS_QUERY,
    TYPE,
    VELOCITY,
    VERSION,
    Home,
    Identify,
    JogBy,
    JogStop,
    JogTo,
    Kill,
    MotorStatus,
    Query,
    Reset,
    SetRate,
)
from headd.sim.clock import SimClock
from headd.sim.mechanics import SimHead
from headd.sim.pmac_server import PmacServer
from tests.conftest import BUILTIN_DIALECT_FILE, altered_dialect

BUILTIN = builtin_dialect()

# What the driver wrote before its dialect was a table (drivers/pmac.py of the commit
# before: its builders' output, byte for byte).
BEFORE = [
    ([JogTo(1, 2000)], "#1J=2000"),
    ([JogTo(3, 1234.5)], "#3J=1234.5"),
    ([JogTo(1, 5.5556e-6)], "#1J=0.0000055556"),
    ([JogTo(m, 100.0 * m) for m in (1, 2, 3, 4)], "#1J=100 #2J=200 #3J=300 #4J=400"),
    ([JogStop(2)], "#2J/"), ([Kill(4)], "#4K"), ([Home(1)], "#1HM"),
    ([SetRate(3, JOG_ACCEL, 0.0125)], "I319=0.0125"),
    ([SetRate(m, JOG_SPEED, 1.5) for m in (1, 2)], "I122=1.5 I222=1.5"),
    ([Query(2, JOG_SPEED)], "I222"),
    ([Identify(TYPE), Identify(VERSION)], "TYPE VERSION"), ([Reset()], "$$$"),
]


@pytest.mark.parametrize("commands,line", BEFORE)
def test_the_built_in_table_writes_what_the_driver_wrote_before(commands, line):
    assert BUILTIN.format_line(commands) == line
    assert BUILTIN.parse_line(line) == commands


def test_the_built_in_table_frames_and_codes_as_before():
    # The one change since: a state read addresses each motor once (16 bytes fewer).
    assert BUILTIN.state_query([1, 2, 3, 4])[0] == "#1PV?#2PV?#3PV?#4PV?"
    assert BUILTIN.line_end == b"\r" and BUILTIN.clear == b"\x18"
    assert BUILTIN.error_reply(3) == b"\x07ERR003\r" and BUILTIN.error_reply(13) == b"\x07ERR013\r"
    assert BUILTIN.reply(["0", "12"]) == b"0\r12\r\x06"
    assert BUILTIN.parse_reply(b"0\r12\r\x06") == (["0", "12"], None)
    assert BUILTIN.parse_reply(b"\x07ERR011\r") == ([], 11)
    assert BUILTIN.parse_reply(b"\x06") == ([], None)
    assert BUILTIN.parse_reply(b"0\r") is None and BUILTIN.parse_reply(b"\x07ERR01") is None
    codes = {name: BUILTIN.code(name) for name in (pmac.UNKNOWN_COMMAND, pmac.ILLEGAL_CHARACTER,
                                                  pmac.MOVE_NOT_FINISHED, pmac.OPEN_LOOP,
                                                  pmac.NOT_ACTIVATED)}
    assert codes == {"unknown_command": 3, "illegal_character": 4, "move_not_finished": 11,
                     "open_loop": 12, "not_activated": 13}
    assert BUILTIN.error_text(12) == "motor open loop (killed)"
    assert [BUILTIN.error_class(c).__name__ for c in (3, 4, 11, 12, 13, 999)] == [
        "ProtocolError", "ProtocolError", "FaultError", "FaultError", "NotConfiguredError",
        "ProtocolError"]


@pytest.mark.parametrize("flag,status", [
    ("activated", "800000000000"), ("negative_limit", "400000000000"),
    ("positive_limit", "200000000000"), ("amplifier_enabled", "080000000000"),
    ("open_loop", "040000000000"), ("home_complete", "000000000400"),
    ("fatal_following_error", "000000000004"), ("in_position", "000000000001"),
])
def test_the_built_in_status_bits_are_as_before(flag, status):
    one = MotorStatus(**{f: f == flag for f in pmac.STATUS_FLAGS})
    assert BUILTIN.encode_status(one) == status
    assert BUILTIN.decode_status(status) == one
    with pytest.raises(ValueError, match="12 hex digits"):
        BUILTIN.decode_status(status[1:])


@pytest.mark.parametrize("dialect", [BUILTIN, altered_dialect()], ids=["built-in", "altered"])
@pytest.mark.parametrize("commands", [
    [JogTo(3, 1234.5)], [JogTo(4, -20000)], [JogTo(1, 5.5556e-6)], [JogBy(2, -7.25)],
    [JogStop(2)], [Kill(4)], [Home(1)], [Query(2, POSITION)], [Query(3, VELOCITY)],
    [Query(4, STATUS_QUERY)], [Query(2, JOG_SPEED)], [SetRate(3, JOG_ACCEL, 0.0125)],
    [Identify(TYPE), Identify(VERSION)], [Reset()],
    [JogTo(m, 100.0 * m) for m in (1, 2, 3, 4)],       # as the driver joins one per axis
    [SetRate(m, JOG_SPEED, 1.5) for m in (1, 2)],
])
def test_what_a_dialect_writes_parses_back_to_what_it_wrote(dialect, commands):
    line = dialect.format_line(commands)
    assert dialect.parse_line(line) == commands
    assert dialect.parse_line(line.encode("ascii")) == commands


@pytest.mark.parametrize("dialect", [BUILTIN, altered_dialect()], ids=["built-in", "altered"])
def test_the_state_read_parses_back_and_its_reply_frames(dialect):
    motors = [1, 2, 3, 4]
    line, queries = dialect.state_query(motors)
    assert dialect.parse_line(line) == queries
    assert queries == [Query(m, what) for m in motors
                       for what in (POSITION, VELOCITY, STATUS_QUERY)]
    assert dialect.state_query([3]) == (
        "#3PV?", [Query(3, what) for what in (POSITION, VELOCITY, STATUS_QUERY)])
    status = MotorStatus(True, False, True, True, False, True, False, True)
    answers = ["0", "-12.5", dialect.encode_status(status)]
    assert dialect.parse_reply(dialect.reply(answers)) == (answers, None)
    assert dialect.decode_status(answers[2]) == status
    assert dialect.parse_reply(dialect.error_reply(11)) == ([], 11)


def test_a_state_read_whose_queries_would_run_together_addresses_each():
    """A lab whose jog speed query is ``V?``, a command of the addressed motor (as
    docs/dialect.md's example's ``JS``): ``#3PV?`` would read as a position and that
    query, so each query has its own address, the line the table's checks make sure reads
    back."""
    text = BUILTIN_DIALECT_FILE.read_text(encoding="utf-8")
    assert text.count('jog_speed = "I{motor}22"') == 1
    dialect = parse_dialect(text.replace('jog_speed = "I{motor}22"', 'jog_speed = "V?"'),
                            "lab.toml")
    assert dialect.parse_line("#3PV?") == [Query(3, POSITION), Query(3, JOG_SPEED)]
    line, queries = dialect.state_query([2, 3])
    assert line == "#2P#3P#2V#3V#2?#3?"
    assert queries == [Query(m, what) for what in (POSITION, VELOCITY, STATUS_QUERY)
                       for m in (2, 3)]
    assert dialect.parse_line(line) == queries


def test_a_state_read_whose_forms_each_name_their_motor_sends_no_address():
    """A lab whose state queries name their motor themselves (M-variables, ``M{motor}61``):
    an address before them acts on none of them, so the state read has none and is no
    longer than with each query on its own."""
    text = BUILTIN_DIALECT_FILE.read_text(encoding="utf-8")
    forms = {'position = "P"': 'position = "M{motor}61"',
             'velocity = "V"': 'velocity = "M{motor}66"',
             'status = "?"': 'status = "M{motor}40"'}
    for old, new in forms.items():
        assert text.count(old) == 1
        text = text.replace(old, new)
    dialect = parse_dialect(text, "lab.toml")
    line, queries = dialect.state_query([1, 2, 3, 4])
    assert line == "M161M166M140M261M266M240M361M366M340M461M466M440"
    assert dialect.parse_line(line) == queries
    assert queries == [Query(m, what) for m in (1, 2, 3, 4)
                       for what in (POSITION, VELOCITY, STATUS_QUERY)]


@pytest.mark.parametrize("line,commands", [
    ("", []), ("  \t ", []),
    ("#2j=5 hm k p v ?", [JogTo(2, 5.0), Home(2), Kill(2), Query(2, POSITION),
                          Query(2, VELOCITY), Query(2, STATUS_QUERY)]),
    ("J:-1.5 J/", [JogBy(1, -1.5), JogStop(1)]),        # motor 1 until one is addressed
    ("#3J=.5#4J=+7.", [JogTo(3, 0.5), JogTo(4, 7.0)]),
    ("i0122=2 I122", [SetRate(1, JOG_SPEED, 2.0), Query(1, JOG_SPEED)]),
    ("I1219=0.5", [SetRate(12, JOG_ACCEL, 0.5)]),      # I-variables of motor 12
    ("type version VERSIONP", [Identify(TYPE), Identify(VERSION), Identify(VERSION),
                               Query(1, POSITION)]),
    ("$$$#1P", [Reset(), Query(1, POSITION)]),
    ("#9HM", [Home(9)]),          # a motor that is not there is the controller's to refuse
])
def test_lines_the_controller_accepts(line, commands):
    assert BUILTIN.parse_line(line) == commands


@pytest.mark.parametrize("line,error", [
    (b"#1P\x01", pmac.ILLEGAL_CHARACTER), (b"#1P;", pmac.ILLEGAL_CHARACTER),
    (b"\xff", pmac.ILLEGAL_CHARACTER), (b"#1P\r", pmac.ILLEGAL_CHARACTER),
    (b"#1J=5 junk", pmac.UNKNOWN_COMMAND), (b"#1J=", pmac.UNKNOWN_COMMAND),
    (b"#1J=1e3", pmac.UNKNOWN_COMMAND), (b"#1 J = 5", pmac.UNKNOWN_COMMAND),
    (b"#", pmac.UNKNOWN_COMMAND), (b"$$", pmac.UNKNOWN_COMMAND),
    (b"I", pmac.UNKNOWN_COMMAND), (b"typo", pmac.UNKNOWN_COMMAND),
    (b"#-1P", pmac.UNKNOWN_COMMAND), (b"I122==5", pmac.UNKNOWN_COMMAND),
    (b"I5", pmac.UNKNOWN_COMMAND),       # an I-variable the dialect has no form for
])
def test_lines_the_controller_refuses_whole(line, error):
    with pytest.raises(pmac.LineRefused) as refused:
        BUILTIN.parse_line(line)
    code = BUILTIN.code(error)
    assert refused.value.error == error and refused.value.code == code
    assert f"ERR{code:03d}" in str(refused.value)


def test_a_renamed_form_is_the_only_spelling_of_its_command():
    altered = altered_dialect()
    assert altered.parse_line("#2KILL #3JS=1.5 #3JS") == [Kill(2), SetRate(3, JOG_SPEED, 1.5),
                                                          Query(3, JOG_SPEED)]
    for line in ("#2K", "I322=1.5"):
        with pytest.raises(pmac.LineRefused):
            altered.parse_line(line)
    with pytest.raises(ProtocolError, match="malformed error reply"):
        altered.parse_reply(b"\x02ERR003\r")          # the built-in error's words
    assert altered.parse_reply(b"\x07ERR003\r") is None   # BEL is nothing to it: no end yet


@pytest.mark.parametrize("raw,why", [
    (b"0\r\x80\r\x06", "non-ASCII"), (b"0\x06", "not terminated"),
    (b"\x07ERR3\r", "malformed error reply"), (b"\x07ERRX03\r", "malformed error reply"),
])
def test_bytes_that_cannot_be_a_reply_are_a_protocol_error(raw, why):
    with pytest.raises(ProtocolError, match=why):
        BUILTIN.parse_reply(raw)


@pytest.mark.parametrize("dialect", [BUILTIN, altered_dialect()], ids=["built-in", "altered"])
def test_the_simulator_answers_by_the_grammar(dialect):
    """A refused line executes nothing of itself, even its valid first command."""
    head = SimHead(KIEL, SimClock())
    server = PmacServer(head, dialect=dialect)
    home = dialect.format(Home(1))
    unknown = dialect.error_reply(dialect.code(pmac.UNKNOWN_COMMAND))
    assert server.execute(f"{home} junk".encode()) == unknown
    assert server.execute(f"{home}\x01".encode()) == dialect.error_reply(
        dialect.code(pmac.ILLEGAL_CHARACTER))
    assert not head.axes[1].homing
    line = dialect.format_line([Home(1), Query(2, POSITION)])
    assert server.execute(line.encode()) == dialect.reply(["0"])
    assert head.axes[1].homing and not head.axes[2].homing
    assert server.execute(dialect.format(SetRate(2, JOG_SPEED, 2.5)).encode()) == dialect.reply([])
    assert head.axes[2].jog_speed == 2.5
    assert server.execute(dialect.format(Query(2, JOG_SPEED)).encode()) == dialect.reply(["2.5"])
    assert server.execute(dialect.format(Kill(3)).encode()) == dialect.reply([])
    assert head.axes[3].open_loop
    assert server.execute(dialect.format(JogTo(3, 10)).encode()) == dialect.error_reply(
        dialect.code(pmac.OPEN_LOOP))


@pytest.mark.parametrize("value", [1e-300, -5e-7, 1e15, -1e300, 1e308])
def test_format_number_refuses_what_it_cannot_write_in_few_digits(value):
    """Issue 28 (6): 1e-300 was written as 0.000... in 300 characters."""
    with pytest.raises(ValueError, match="beyond what the controller is written"):
        pmac.format_number(value)


def test_format_number_writes_at_most_seventeen_characters():
    values = [0.0, 1e-6, -1e-6, 5.5556e-6, 0.0027777777777, 1 / 3, 123456.789, -98765.4321,
              999999999999999.0, -999999999999999.0, 2.0 ** 49 + 0.5]
    for value in values:
        text = pmac.format_number(value)
        assert len(text) <= 17, (value, text)
        assert float(text) == pytest.approx(value, rel=1e-9), (value, text)
