"""The PMAC-style ASCII dialect spoken by the TRC heads' controller (docs/design.md, "The TRC
controller").

Every byte, code, bit and command form of the dialect is defined here and
nowhere else, so that it can be checked against the real unit in one place.
The driver (``headd.drivers.trc``) builds requests and parses replies with these
helpers; whoever reads a command line (the simulated controller that answers it, a
bench that watches what is sent) parses it with :func:`parse_line` into the typed
commands below.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from headd.drivers.errors import FaultError, HeadError, NotConfiguredError, ProtocolError

CR = b"\r"
ACK = b"\x06"
BEL = b"\x07"
CTRL_X = b"\x18"     # "clear communication buffers": drops a partial command line

# Error codes (I6 = 1 style reply: BEL "ERRnnn" CR) and how the driver reads them.
ERR_UNKNOWN_COMMAND = 3
ERR_ILLEGAL_CHARACTER = 4
ERR_MOVE_NOT_FINISHED = 11
ERR_OPEN_LOOP = 12
ERR_NOT_ACTIVATED = 13

ERROR_TEXT: dict[int, str] = {
    ERR_UNKNOWN_COMMAND: "unknown command or bad data",
    ERR_ILLEGAL_CHARACTER: "illegal character",
    ERR_MOVE_NOT_FINISHED: "previous move not finished",
    ERR_OPEN_LOOP: "motor open loop (killed)",
    ERR_NOT_ACTIVATED: "motor not activated",
}
ERROR_CLASS: dict[int, type[HeadError]] = {
    ERR_UNKNOWN_COMMAND: ProtocolError,
    ERR_ILLEGAL_CHARACTER: ProtocolError,
    ERR_MOVE_NOT_FINISHED: FaultError,
    ERR_OPEN_LOOP: FaultError,
    ERR_NOT_ACTIVATED: NotConfiguredError,
}

# Status: 12 hex digits = two 24-bit words.
W1_ACTIVATED = 23
W1_NEGATIVE_LIMIT = 22
W1_POSITIVE_LIMIT = 21
W1_AMPLIFIER_ENABLED = 19
W1_OPEN_LOOP = 18
W2_HOME_COMPLETE = 10
W2_FATAL_FOLLOWING_ERROR = 2
W2_IN_POSITION = 0

# Motor I-variables: "I" + motor number + two digits.
IVAR_JOG_ACCEL = 19   # counts/ms^2
IVAR_JOG_SPEED = 22   # counts/ms

IDENTIFY = ("TYPE", "VERSION")
RESET = "$$$"

# The form of each answer, so that a reply meant for another request is told from its
# own: positions, velocities and I-variables are numbers, a status is 12 hex digits,
# TYPE and VERSION are text (never a bare number).
NUMBER = "number"
STATUS = "status"
TEXT = "text"
IDENTIFY_FORMS = (TEXT, TEXT)
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)"
_NUMBER_RE = re.compile(_NUMBER)
_HEX = frozenset("0123456789ABCDEFabcdef")


@dataclass(frozen=True)
class MotorStatus:
    activated: bool
    negative_limit: bool
    positive_limit: bool
    amplifier_enabled: bool
    open_loop: bool
    home_complete: bool
    fatal_following_error: bool
    in_position: bool

    def encode(self) -> str:
        w1 = (_bit(self.activated, W1_ACTIVATED) | _bit(self.negative_limit, W1_NEGATIVE_LIMIT)
              | _bit(self.positive_limit, W1_POSITIVE_LIMIT)
              | _bit(self.amplifier_enabled, W1_AMPLIFIER_ENABLED)
              | _bit(self.open_loop, W1_OPEN_LOOP))
        w2 = (_bit(self.home_complete, W2_HOME_COMPLETE)
              | _bit(self.fatal_following_error, W2_FATAL_FOLLOWING_ERROR)
              | _bit(self.in_position, W2_IN_POSITION))
        return f"{w1:06X}{w2:06X}"

    @classmethod
    def decode(cls, text: str) -> MotorStatus:
        if not answer_fits(STATUS, text):
            raise ValueError(f"status {text!r} is not 12 hex digits")
        w1, w2 = int(text[:6], 16), int(text[6:], 16)
        return cls(
            activated=bool(w1 >> W1_ACTIVATED & 1),
            negative_limit=bool(w1 >> W1_NEGATIVE_LIMIT & 1),
            positive_limit=bool(w1 >> W1_POSITIVE_LIMIT & 1),
            amplifier_enabled=bool(w1 >> W1_AMPLIFIER_ENABLED & 1),
            open_loop=bool(w1 >> W1_OPEN_LOOP & 1),
            home_complete=bool(w2 >> W2_HOME_COMPLETE & 1),
            fatal_following_error=bool(w2 >> W2_FATAL_FOLLOWING_ERROR & 1),
            in_position=bool(w2 >> W2_IN_POSITION & 1),
        )


def answer_fits(form: str, answer: str) -> bool:
    """Whether one answer has ``form`` (NUMBER, STATUS or TEXT)."""
    if form == NUMBER:
        return _NUMBER_RE.fullmatch(answer) is not None
    if form == STATUS:
        return len(answer) == 12 and set(answer) <= _HEX
    text = answer.strip()
    return bool(text) and _NUMBER_RE.fullmatch(text) is None


def _bit(flag: bool, n: int) -> int:
    return (1 << n) if flag else 0


def format_number(value: float) -> str:
    """A number as the controller reads it: an integer where it is one, else 4 decimals."""
    if not math.isfinite(value):
        raise ValueError(f"{value} is not finite")
    if value == int(value) and abs(value) < 1e15:
        return str(int(value))
    # Ten significant digits in plain decimals (no exponent for the controller's parser):
    # a rate of 5.5556e-6 counts/ms^2 keeps its value.
    decimals = max(0, 9 - math.floor(math.log10(abs(value))))
    return f"{value:.{decimals}f}".rstrip("0").rstrip(".")


def jog_absolute(motor: int, counts: float) -> str:
    return f"#{motor}J={format_number(counts)}"


def jog_stop(motor: int) -> str:
    return f"#{motor}J/"


def kill(motor: int) -> str:
    return f"#{motor}K"


def home(motor: int) -> str:
    return f"#{motor}HM"


# What a motor query asks for (``Query.what``).
POSITION, VELOCITY, STATUS_QUERY = "P", "V", "?"


def query_position(motor: int) -> str:
    return f"#{motor}{POSITION}"


def query_velocity(motor: int) -> str:
    return f"#{motor}{VELOCITY}"


def query_status(motor: int) -> str:
    return f"#{motor}{STATUS_QUERY}"


def ivar(motor: int, number: int) -> str:
    return f"I{motor}{number:02d}"


def set_ivar(motor: int, number: int, value: float) -> str:
    return f"{ivar(motor, number)}={format_number(value)}"


def state_query(motors: list[int]) -> str:
    """The one line that reads every motor's position, velocity and status."""
    return ("".join(query_position(m) for m in motors) + "".join(query_velocity(m) for m in motors)
            + "".join(query_status(m) for m in motors))


def state_forms(motors: list[int]) -> tuple[str, ...]:
    """The forms of the answers to :func:`state_query`, in order."""
    return (NUMBER,) * (2 * len(motors)) + (STATUS,) * len(motors)


def error_reply(code: int) -> bytes:
    return BEL + f"ERR{code:03d}".encode() + CR


def parse_reply(raw: bytes) -> tuple[list[str], int | None] | None:
    """Frame a reply. ``None`` while incomplete; else (answers, error code or None).

    A reply is CR-terminated answers followed by ACK, or BEL ``ERRnnn`` CR. Raises
    :class:`ProtocolError` on bytes that cannot belong to a reply.
    """
    bel = raw.find(BEL)
    ack = raw.find(ACK)
    if bel >= 0 and (ack < 0 or bel < ack):
        end = raw.find(CR, bel)
        if end < 0:
            return None
        body = raw[bel + 1:end]
        if not (len(body) == 6 and body[:3] == b"ERR" and body[3:].isdigit()):
            raise ProtocolError(f"malformed error reply {body!r}", raw=bytes(raw))
        return [], int(body[3:])
    if ack < 0:
        return None
    body = raw[:ack]
    if any(b > 0x7E or (b < 0x20 and b != 0x0D) for b in body):
        raise ProtocolError("non-ASCII bytes in reply", raw=bytes(raw))
    if body and not body.endswith(CR):
        raise ProtocolError("reply answer not terminated by CR", raw=bytes(raw))
    answers = body.decode("ascii").split("\r")[:-1] if body else []
    return answers, None


# ---- command lines ------------------------------------------------------------------------
# A line is commands one after the other, spaces between them optional: "#1J=100 #2J=-5",
# "#1P#2P", "I122=0.5", "TYPE VERSION". "#n" addresses motor n for the motor commands
# after it on the line (motor 1 until then).
@dataclass(frozen=True)
class JogTo:
    motor: int
    counts: float


@dataclass(frozen=True)
class JogBy:
    motor: int
    counts: float


@dataclass(frozen=True)
class JogStop:
    motor: int


@dataclass(frozen=True)
class Home:
    motor: int


@dataclass(frozen=True)
class Kill:
    motor: int


@dataclass(frozen=True)
class Query:
    """P (position, counts), V (velocity, counts/ms) or ? (status) of one motor."""

    motor: int
    what: str


@dataclass(frozen=True)
class IVariable:
    """I-variable ``number`` set to ``value``, or read (``value`` None)."""

    number: int
    value: float | None = None


@dataclass(frozen=True)
class Identify:
    what: str                       # one of IDENTIFY


@dataclass(frozen=True)
class Reset:
    pass


MotorCommand = JogTo | JogBy | JogStop | Home | Kill | Query
Command = MotorCommand | IVariable | Identify | Reset

_TOKEN = re.compile(rf"""
    \s*(?:
      \#(?P<motor>\d+)
    | (?P<reset>\$\$\$)
    | (?P<ident>TYPE|VERSION)
    | I(?P<ivar>\d+)(?:=(?P<ivalue>{_NUMBER}))?
    | J=(?P<jabs>{_NUMBER})
    | J:(?P<jrel>{_NUMBER})
    | (?P<jstop>J/)
    | (?P<home>HM)
    | (?P<kill>K)
    | (?P<query>[PV?])
    )""", re.VERBOSE | re.IGNORECASE)
_LEGAL = frozenset("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789#=:/?.$+- \t")


class LineRefused(ValueError):
    """A command line the controller refuses as a whole, executing none of it: ``code``
    is ERR_ILLEGAL_CHARACTER or ERR_UNKNOWN_COMMAND."""

    def __init__(self, code: int, line: str) -> None:
        super().__init__(f"ERR{code:03d} {ERROR_TEXT[code]}: {line!r}")
        self.code = code


def parse_line(line: bytes | str) -> list[Command]:
    """The commands of one command line (without its CR), in order. Raises
    :class:`LineRefused`: ERR004 for a character outside the dialect, ERR003 for
    anything that is not a command (the whole line: nothing of it is executed)."""
    text = line.decode("latin-1") if isinstance(line, bytes) else line
    if any(c not in _LEGAL for c in text):
        raise LineRefused(ERR_ILLEGAL_CHARACTER, text)
    commands: list[Command] = []
    motor = 1
    pos = 0
    while pos < len(text) and text[pos:].strip():
        m = _TOKEN.match(text, pos)
        if m is None:
            raise LineRefused(ERR_UNKNOWN_COMMAND, text)
        pos = m.end()
        kind = m.lastgroup
        if kind == "motor":
            motor = int(m.group("motor"))
        elif kind == "reset":
            commands.append(Reset())
        elif kind == "ident":
            commands.append(Identify(m.group("ident").upper()))
        elif m.group("ivar") is not None:
            value = m.group("ivalue")
            commands.append(IVariable(int(m.group("ivar")),
                                      None if value is None else float(value)))
        else:
            commands.append(_motor_command(m, motor))
    return commands


def _motor_command(m: re.Match[str], motor: int) -> Command:
    if m.group("jabs") is not None:
        return JogTo(motor, float(m.group("jabs")))
    if m.group("jrel") is not None:
        return JogBy(motor, float(m.group("jrel")))
    if m.group("jstop"):
        return JogStop(motor)
    if m.group("home"):
        return Home(motor)
    if m.group("kill"):
        return Kill(motor)
    return Query(motor, m.group("query").upper())
