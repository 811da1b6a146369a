"""The PMAC-style ASCII dialect of the TRC heads' controller at work (docs/design.md, "The
TRC controller"; docs/dialect.md).

What the dialect is — every byte, code, bit and command form — is data: the built-in
table ``pmac.toml`` beside this module, or a lab's own file in its place, loaded and
checked by :mod:`headd.drivers.dialect`. Here are the typed commands and
:class:`PmacDialect`, which writes them as command lines, reads a command line back into
them (:meth:`PmacDialect.parse_line`: the one grammar that the simulated controller
answers by and the soak bench counts moves with) and frames and reads replies.
"""

from __future__ import annotations

import math
import re
import string
from collections.abc import Iterable
from dataclasses import dataclass, fields

from headd.drivers.errors import FaultError, HeadError, NotConfiguredError, ProtocolError

# The forms of answers, so that a reply meant for another request is told from its own:
# positions, velocities and rates are numbers, a status is hex digits, TYPE and VERSION
# are text (never a bare number).
NUMBER = "number"
STATUS = "status"
TEXT = "text"

# What a query asks for (Query.what), what a rate setting sets (SetRate.what), what an
# identification asks (Identify.what): each also the name of its form in the table.
POSITION, VELOCITY, STATUS_QUERY = "position", "velocity", "status"
JOG_SPEED, JOG_ACCEL = "jog_speed", "jog_accel"
TYPE, VERSION = "type", "version"
ANSWER_FORM = {POSITION: NUMBER, VELOCITY: NUMBER, STATUS_QUERY: STATUS, JOG_SPEED: NUMBER,
               JOG_ACCEL: NUMBER, TYPE: TEXT, VERSION: TEXT}

# The errors the driver and the simulator name (a table gives each its code).
UNKNOWN_COMMAND = "unknown_command"
ILLEGAL_CHARACTER = "illegal_character"
MOVE_NOT_FINISHED = "move_not_finished"
OPEN_LOOP = "open_loop"
NOT_ACTIVATED = "not_activated"
ERROR_KINDS: dict[str, type[HeadError]] = {"protocol": ProtocolError, "fault": FaultError,
                                           "not_configured": NotConfiguredError}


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


STATUS_FLAGS = tuple(f.name for f in fields(MotorStatus))


# ---- the commands ------------------------------------------------------------------------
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
    """One motor's position, velocity, status, jog speed or jog acceleration."""

    motor: int
    what: str


@dataclass(frozen=True)
class SetRate:
    """One motor's jog speed [counts/ms] or acceleration [counts/ms^2] set to ``value``."""

    motor: int
    what: str
    value: float


@dataclass(frozen=True)
class Identify:
    what: str                       # TYPE or VERSION


@dataclass(frozen=True)
class Reset:
    pass


Command = JogTo | JogBy | JogStop | Home | Kill | Query | SetRate | Identify | Reset
ADDRESS = "address"                 # the form that addresses a motor; not itself a command
# Each form of the table's [commands] but the address: its command's class and ``what``.
COMMAND_KINDS: dict[str, tuple[type, str | None]] = {
    "jog_to": (JogTo, None), "jog_by": (JogBy, None), "jog_stop": (JogStop, None),
    "home": (Home, None), "kill": (Kill, None),
    POSITION: (Query, POSITION), VELOCITY: (Query, VELOCITY), STATUS_QUERY: (Query, STATUS_QUERY),
    JOG_SPEED: (Query, JOG_SPEED), f"set_{JOG_SPEED}": (SetRate, JOG_SPEED),
    JOG_ACCEL: (Query, JOG_ACCEL), f"set_{JOG_ACCEL}": (SetRate, JOG_ACCEL),
    TYPE: (Identify, TYPE), VERSION: (Identify, VERSION), "reset": (Reset, None),
}
_VALUED = (JogTo, JogBy, SetRate)
STATE_QUERIES = (POSITION, VELOCITY, STATUS_QUERY)       # what a state read asks of a motor
POSITION_ONLY = (POSITION,)         # what a read of positions alone asks of a motor
_UNADDRESSED = (Identify, Reset)


# Each command's form by its class and what it is of (None for a class of one form).
_FORM_NAMES: dict[tuple[type, str | None], str] = {kind: name for name, kind
                                                    in COMMAND_KINDS.items()}


def form_name(command: Command) -> str:
    """The name of the form that writes ``command`` (one lookup: every line written asks)."""
    return _FORM_NAMES[type(command), getattr(command, "what", None)]


def placeholders(name: str) -> tuple[set[str], set[str]]:
    """The placeholders form ``name`` must have, and those it may have."""
    if name == ADDRESS:
        return {"motor"}, {"motor"}
    cls, _ = COMMAND_KINDS[name]
    if cls in _UNADDRESSED:
        return set(), set()
    needed = {"value"} if cls in _VALUED else set()
    return needed, needed | {"motor"}


# What format_number writes: integers below NUMBER_MAX, fractions down to NUMBER_MIN (ten
# significant digits), so at most 16 digits either way; a number beyond is refused, not
# written as the hundreds of digits a float can take in plain decimals.
NUMBER_MAX = 1e15
NUMBER_MIN = 1e-6


def format_number(value: float) -> str:
    """A number as the controller reads it: an integer where it is one, else up to ten
    significant digits in plain decimals (no exponent for the controller's parser: a rate
    of 5.5556e-6 counts/ms^2 keeps its value). Zero, or a magnitude in [NUMBER_MIN,
    NUMBER_MAX); anything else raises ValueError."""
    if not math.isfinite(value):
        raise ValueError(f"{value} is not finite")
    if value != 0 and not NUMBER_MIN <= abs(value) < NUMBER_MAX:
        raise ValueError(f"{value:.4g} is beyond what the controller is written: a magnitude "
                         f"in [{NUMBER_MIN:g}, {NUMBER_MAX:g}), or 0")
    if value == int(value):
        return str(int(value))
    decimals = max(0, 9 - math.floor(math.log10(abs(value))))
    return f"{value:.{decimals}f}".rstrip("0").rstrip(".")


class Form:
    """One form: its template, written with :meth:`write` and matched by a regex made
    from it (the literal text escaped, each placeholder a group of its pattern)."""

    def __init__(self, template: str, patterns: dict[str, str], case_sensitive: bool) -> None:
        self.template = template
        self.fields: list[str] = []
        regex = ""
        for literal, field, spec, conversion in string.Formatter().parse(template):
            regex += re.escape(literal)
            if field is None:
                continue
            if field not in patterns or spec or conversion:
                shown = (field + (f"!{conversion}" if conversion else "")
                         + (f":{spec}" if spec else ""))
                allowed = ", ".join(f"{{{p}}}" for p in patterns)
                raise ValueError(f"{{{shown}}} is not a placeholder of it: allowed "
                                 f"{'is' if len(patterns) == 1 else 'are'} {allowed}")
            if field in self.fields:
                raise ValueError(f"{{{field}}} is given twice")
            self.fields.append(field)
            regex += f"(?P<{field}>(?:{patterns[field]}))"
        try:
            self.regex = re.compile(regex, 0 if case_sensitive else re.IGNORECASE)
        except re.error as err:      # a placeholder's pattern that does not fit in a form
            raise ValueError(f"its pattern does not compile: {err}") from None

    def write(self, **values: str) -> str:
        return self.template.format(**values)

    @property
    def literal(self) -> str:
        """The form's own text, without its placeholders."""
        return "".join(lit for lit, *_ in string.Formatter().parse(self.template))


@dataclass(frozen=True)
class ErrorCode:
    name: str
    code: int
    text: str
    kind: str                       # a key of ERROR_KINDS


@dataclass(frozen=True)
class DialectTable:
    """A dialect's values, as :mod:`headd.drivers.dialect` has checked them."""

    source: str
    line_end: str
    clear: str
    separator: str
    query_separator: str
    case_sensitive: bool
    forms: dict[str, str]
    answer_end: str
    reply_end: str
    error: str
    code_digits: int
    number: str
    status_digits: int
    status_bits: dict[str, int]
    errors: tuple[ErrorCode, ...]


class LineRefused(ValueError):
    """A command line the controller refuses as a whole, executing none of it: ``error``
    is ILLEGAL_CHARACTER or UNKNOWN_COMMAND, ``code`` its code."""

    def __init__(self, error: ErrorCode, line: str) -> None:
        super().__init__(f"ERR{error.code:03d} {error.text}: {line!r}")
        self.error = error.name
        self.code = error.code


class PmacDialect:
    """One dialect of the controller: writes commands, reads lines, frames replies."""

    def __init__(self, table: DialectTable) -> None:
        t = self.table = table
        self.source = t.source
        self.line_end = t.line_end.encode("ascii")
        self.clear = t.clear.encode("ascii")
        self.reply_end = t.reply_end.encode("ascii")
        self.answer_end = t.answer_end.encode("ascii")
        patterns = {"motor": "[0-9]+", "value": t.number}
        self.forms = {name: Form(text, patterns, t.case_sensitive)
                      for name, text in t.forms.items()}
        self._number = re.compile(t.number)
        self._errors = {e.code: e for e in t.errors}
        self._error_names = {e.name: e for e in t.errors}
        self._error_start = t.error[0].encode("ascii")
        self._error_stop = t.error[-1].encode("ascii")
        self._error_body = Form(t.error[1:-1], {"code": f"[0-9]{{{t.code_digits}}}"},
                                True).regex
        # Letters, digits, blanks, what numbers are written with, and the forms' own text.
        self.legal = frozenset(string.ascii_letters + string.digits + " \t+-."
                               + "".join(f.literal for f in self.forms.values()))

    # ---- writing commands --------------------------------------------------------------
    def format(self, command: Command) -> str:
        """One command as its form writes it (motor commands with their address)."""
        form = self.forms[form_name(command)]
        values: dict[str, str] = {}
        if isinstance(command, _VALUED):
            values["value"] = format_number(command.value if isinstance(command, SetRate)
                                            else command.counts)
        if isinstance(command, _UNADDRESSED):
            return form.write()
        if "motor" in form.fields:
            return form.write(motor=str(command.motor), **values)
        return self.forms[ADDRESS].write(motor=str(command.motor)) + form.write(**values)

    def format_line(self, commands: Iterable[Command], *, queries: bool = False) -> str:
        """Commands as one line, joined by the separator (``queries``: the query
        separator of the state read)."""
        sep = self.table.query_separator if queries else self.table.separator
        return sep.join(self.format(c) for c in commands)

    def state_query(self, motors: list[int],
                    what: tuple[str, ...] = STATE_QUERIES) -> tuple[str, list[Query]]:
        """The one line that reads each of ``motors``' position, velocity and status (or
        only ``what`` of them: a vergence cycle's position alone, :data:`POSITION_ONLY`),
        and its queries in the order of their answers. Each motor's queries follow its
        address once (``#3PV?``: an address holds for the motor commands after it on the
        line), 4 bytes a motor fewer than each with its own; where the dialect would read
        that line otherwise (a lab's forms that run together), each query has its address
        (``#3P#3V#3?``), as the table's checks make sure reads back."""
        by_motor = [Query(m, w) for m in motors for w in what]
        line = self.table.query_separator.join(self._addressed_once(m, what) for m in motors)
        try:
            if self.parse_line(line) == by_motor:
                return line, by_motor
        except LineRefused:
            pass
        by_what = [Query(m, w) for w in what for m in motors]
        return self.format_line(by_what, queries=True), by_what

    def _addressed_once(self, motor: int, what: tuple[str, ...]) -> str:
        """``motor``'s queries ``what`` after its one address (a form that names its motor
        itself writes it; ``str.format`` leaves out a value a form has no place for). No
        address where every one of them names its motor: it would only add bytes."""
        forms = [self.forms[w] for w in what]
        address = (self.forms[ADDRESS].write(motor=str(motor))
                   if any("motor" not in f.fields for f in forms) else "")
        return address + self.table.query_separator.join(f.write(motor=str(motor))
                                                         for f in forms)

    # ---- reading command lines ---------------------------------------------------------
    def parse_line(self, line: bytes | str) -> list[Command]:
        """The commands of one command line (without its end), in order. Raises
        :class:`LineRefused`: illegal_character for a character outside the dialect,
        unknown_command for anything that is not a command (the whole line: nothing of it
        is executed). Where forms overlap, the longest match is the command."""
        text = line.decode("latin-1") if isinstance(line, bytes) else line
        if any(c not in self.legal for c in text):
            raise LineRefused(self._error_names[ILLEGAL_CHARACTER], text)
        commands: list[Command] = []
        motor, pos = 1, 0
        while True:
            while pos < len(text) and text[pos] in " \t":
                pos += 1
            if pos == len(text):
                return commands
            best: tuple[str, re.Match[str]] | None = None
            for name, form in self.forms.items():
                m = form.regex.match(text, pos)
                if m is not None and m.end() > pos and (best is None or m.end() > best[1].end()):
                    best = (name, m)
            if best is None:
                raise LineRefused(self._error_names[UNKNOWN_COMMAND], text)
            name, m = best
            pos = m.end()
            if name == ADDRESS:
                motor = int(m["motor"])
            else:
                commands.append(_command(name, m, motor))

    # ---- replies -----------------------------------------------------------------------
    def error_reply(self, code: int) -> bytes:
        return self.table.error.format(code=f"{code:0{self.table.code_digits}d}").encode()

    def reply(self, answers: Iterable[str]) -> bytes:
        """An accepted line's reply: each answer, then the reply's end."""
        end = self.table.answer_end
        return "".join(a + end for a in answers).encode("ascii") + self.reply_end

    def parse_reply(self, raw: bytes) -> tuple[list[str], int | None] | None:
        """Frame a reply. ``None`` while incomplete; else (answers, error code or None).
        Raises :class:`ProtocolError` on bytes that cannot belong to a reply."""
        start = raw.find(self._error_start)
        end = raw.find(self.reply_end)
        if start >= 0 and (end < 0 or start < end):
            stop = raw.find(self._error_stop, start + 1)
            if stop < 0:
                return None
            body = raw[start + 1:stop]
            m = self._error_body.fullmatch(body.decode("latin-1"))
            if m is None:
                raise ProtocolError(f"malformed error reply {body!r}", raw=bytes(raw))
            return [], int(m["code"])
        if end < 0:
            return None
        body = raw[:end]
        cut = self.answer_end[0]
        if any(b > 0x7E or (b < 0x20 and b != cut) for b in body):
            raise ProtocolError("non-ASCII bytes in reply", raw=bytes(raw))
        if body and not body.endswith(self.answer_end):
            raise ProtocolError(f"reply answer not terminated by {self.answer_end!r}",
                                raw=bytes(raw))
        answers = body.decode("ascii").split(self.table.answer_end)[:-1] if body else []
        return answers, None

    def answer_fits(self, form: str, answer: str) -> bool:
        """Whether one answer has ``form`` (NUMBER, STATUS or TEXT)."""
        if form == NUMBER:
            return self._number.fullmatch(answer) is not None
        if form == STATUS:
            return len(answer) == self.table.status_digits and all(
                c in string.hexdigits for c in answer)
        text = answer.strip()
        return bool(text) and self._number.fullmatch(text) is None

    def encode_status(self, status: MotorStatus) -> str:
        bits = self.table.status_bits
        value = sum(1 << bits[name] for name in STATUS_FLAGS if getattr(status, name))
        return f"{value:0{self.table.status_digits}X}"

    def decode_status(self, text: str) -> MotorStatus:
        if not self.answer_fits(STATUS, text):
            raise ValueError(f"status {text!r} is not {self.table.status_digits} hex digits")
        value = int(text, 16)
        return MotorStatus(**{name: bool(value >> self.table.status_bits[name] & 1)
                              for name in STATUS_FLAGS})

    # ---- error codes -------------------------------------------------------------------
    def code(self, name: str) -> int:
        """The code of the error named ``name`` (e.g. OPEN_LOOP)."""
        return self._error_names[name].code

    def error_text(self, code: int) -> str:
        error = self._errors.get(code)
        return error.text if error is not None else "unknown error"

    def error_class(self, code: int) -> type[HeadError]:
        """What the driver raises for a refusal with ``code`` (unknown codes: protocol)."""
        error = self._errors.get(code)
        return ERROR_KINDS[error.kind] if error is not None else ProtocolError


def make_command(name: str, motor: int, value: float = 0.0) -> Command:
    """The command of form ``name`` for ``motor`` (where it takes one) with ``value``
    (where it takes one)."""
    cls, what = COMMAND_KINDS[name]
    if cls in (JogTo, JogBy):
        return cls(motor, value)
    if cls is SetRate:
        return SetRate(motor, what, value)
    if cls is Query:
        return Query(motor, what)
    if cls is Identify:
        return Identify(what)
    if cls is Reset:
        return Reset()
    return cls(motor)


def _command(name: str, m: re.Match[str], motor: int) -> Command:
    if m.groupdict().get("motor") is not None:
        motor = int(m["motor"])
    value = m.groupdict().get("value")
    return make_command(name, motor, 0.0 if value is None else float(value))
