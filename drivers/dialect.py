"""A dialect of the TRC controller from its TOML table (docs/dialect.md): the built-in one,
``pmac.toml`` (this package's data), or a lab's file in its place.

A table is checked whole when it loads, so that a mistake in it is found before a line
is sent: every key known and present, each of its type, the bytes of the line and the
reply usable for framing, each form with the placeholders its command takes, the
number pattern a regex that reads what headd writes, the status bits within the status
and distinct, the error codes distinct — and no form ambiguous: each command, alone
and followed by any other as the driver joins them, reads back as what it was written
from. Each refusal is a :class:`DialectError` naming the file and the key.
"""

from __future__ import annotations

import functools
import importlib.resources
import itertools
import re
import tomllib
from typing import Any

from headd.drivers.errors import NotConfiguredError
from headd.drivers.pmac import (
    ADDRESS,
    COMMAND_KINDS,
    ERROR_KINDS,
    STATUS_FLAGS,
    DialectTable,
    ErrorCode,
    Form,
    LineRefused,
    PmacDialect,
    form_name,
    format_number,
    make_command,
    placeholders,
)

BUILTIN_FILE = "pmac.toml"
BUILTIN_SOURCE = "the built-in dialect (headd/drivers/pmac.toml)"
REQUIRED_ERRORS = ("unknown_command", "illegal_character", "move_not_finished", "open_loop",
                   "not_activated")
_LINE = ("end", "clear", "separator", "query_separator", "case_sensitive")
_REPLY = ("answer_end", "end", "error", "code_digits", "number", "status_digits")
_ERROR_KEYS = ("code", "text", "kind")
_TABLES = ("line", "commands", "reply", "status", "errors")
_KIND_NAMES = {bool: "true or false", int: "a whole number", str: "a string"}
# Numbers as headd writes them (commands' values; the simulator's answers): the number
# pattern must read each.
_NUMBERS = ("0", "2000", "-1000", "0.5", "-1.5", "0.0125", "0.0000055556", "12.3456",
            "-0.0000", format_number(1234.5))


class DialectError(NotConfiguredError):
    """A dialect table that cannot be used: ``source`` names the file, ``key`` the key."""

    def __init__(self, source: str, key: str | None, message: str) -> None:
        super().__init__(f"{source}: {key}: {message}" if key else f"{source}: {message}")
        self.source = source
        self.key = key


@functools.cache
def builtin_dialect() -> PmacDialect:
    """The built-in dialect, ``pmac.toml``."""
    text = importlib.resources.files(__package__).joinpath(BUILTIN_FILE).read_text("utf-8")
    return parse_dialect(text, BUILTIN_SOURCE)


def parse_dialect(text: str, source: str) -> PmacDialect:
    """The dialect of TOML ``text`` (from ``source``, which errors name), checked whole."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise DialectError(source, None, f"not valid TOML: {err}") from None
    except RecursionError:
        raise DialectError(source, None, "not a dialect: its arrays or tables are nested "
                           "too deeply") from None
    dialect = PmacDialect(_Reader(data, source).table())
    _check_round_trips(dialect, source)
    return dialect


class _Reader:
    """The checks of each key, in the file's order of tables."""

    def __init__(self, data: dict[str, Any], source: str) -> None:
        self.data = data
        self.source = source

    def fail(self, key: str | None, message: str) -> DialectError:
        return DialectError(self.source, key, message)

    def table(self) -> DialectTable:
        for name in self.data:
            if name not in _TABLES:
                raise self.fail(name, f"unknown key; a dialect has the tables "
                                f"{', '.join(f'[{t}]' for t in _TABLES)}")
        line = self.section("line", _LINE)
        reply = self.section("reply", _REPLY)
        commands = self.section("commands", (ADDRESS, *COMMAND_KINDS))
        status = self.section("status", STATUS_FLAGS)
        case_sensitive = self.typed("line.case_sensitive", line["case_sensitive"], bool)
        ends = {k: self.control(f"line.{k}", line[k]) for k in ("end", "clear")}
        if ends["end"] == ends["clear"]:
            raise self.fail("line.clear", "is the same character as line.end")
        answer_end = self.control("reply.answer_end", reply["answer_end"])
        reply_end = self.control("reply.end", reply["end"])
        if reply_end == answer_end:
            raise self.fail("reply.end", "is the same character as reply.answer_end")
        code_digits = self.whole("reply.code_digits", reply["code_digits"], 1, 6)
        status_digits = self.whole("reply.status_digits", reply["status_digits"], 1, 16)
        number = self.number(reply["number"])
        return DialectTable(
            source=self.source, line_end=ends["end"], clear=ends["clear"],
            separator=self.blanks("line.separator", line["separator"]),
            query_separator=self.blanks("line.query_separator", line["query_separator"]),
            case_sensitive=case_sensitive,
            forms={name: self.form(name, commands[name], number, case_sensitive)
                   for name in (ADDRESS, *COMMAND_KINDS)},
            answer_end=answer_end, reply_end=reply_end,
            error=self.error_form(reply["error"], answer_end, reply_end),
            code_digits=code_digits, number=number, status_digits=status_digits,
            status_bits=self.bits(status, status_digits), errors=self.errors(code_digits))

    def section(self, name: str, keys: tuple[str, ...]) -> dict[str, Any]:
        table = self.data.get(name)
        if not isinstance(table, dict):
            raise self.fail(name, "missing: the table [" + name + "] is needed" if table is None
                            else "is not a table")
        for key in table:
            if key not in keys:
                raise self.fail(f"{name}.{key}", f"unknown key; [{name}] has "
                                f"{', '.join(keys)}")
        for key in keys:
            if key not in table:
                what = "command" if name == "commands" else "key"
                raise self.fail(f"{name}.{key}", f"missing {what}: every one of "
                                f"{', '.join(keys)} is needed")
        return table

    def typed(self, key: str, value: Any, kind: type) -> Any:
        if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            raise self.fail(key, f"{value!r} is not {_KIND_NAMES[kind]}")
        return value

    def whole(self, key: str, value: Any, low: int, high: int) -> int:
        if not low <= self.typed(key, value, int) <= high:
            raise self.fail(key, f"{value} is outside {low}-{high}")
        return value

    def control(self, key: str, value: Any) -> str:
        text = self.typed(key, value, str)
        if len(text) != 1 or not (ord(text) < 0x20 or ord(text) == 0x7F):
            raise self.fail(key, f"{text!r} is not one control character (e.g. \"\\r\", "
                            "\"\\u0006\")")
        return text

    def blanks(self, key: str, value: Any) -> str:
        text = self.typed(key, value, str)
        if any(c not in " \t" for c in text):
            raise self.fail(key, f"{text!r}: allowed are only blanks (spaces, tabs) or nothing")
        return text

    def number(self, value: Any) -> str:
        key = "reply.number"
        pattern = self.typed(key, value, str)
        try:
            regex = re.compile(pattern)
        except re.error as err:
            raise self.fail(key, f"the pattern {pattern!r} does not compile: {err}") from None
        try:                         # as a command's {value}, beside a {motor}
            Form("{motor}{value}", {"motor": "[0-9]+", "value": pattern}, True)
        except ValueError as err:
            raise self.fail(key, f"the pattern {pattern!r} cannot be a command's {{value}}: "
                            f"{err}") from None
        if regex.fullmatch("") is not None:
            raise self.fail(key, f"the pattern {pattern!r} matches nothing at all (\"\")")
        for sample in _NUMBERS:
            if regex.fullmatch(sample) is None:
                raise self.fail(key, f"the pattern {pattern!r} does not read {sample!r}, a "
                                "number as headd writes it")
        return pattern

    def form(self, name: str, value: Any, number: str, case_sensitive: bool) -> str:
        key = f"commands.{name}"
        text = self.typed(key, value, str)
        if any(not 0x20 <= ord(c) <= 0x7E for c in text):
            raise self.fail(key, f"{text!r}: a form is printable ASCII")
        try:
            form = Form(text, {"motor": "[0-9]+", "value": number}, case_sensitive)
        except ValueError as err:
            raise self.fail(key, f"{text!r}: {err}") from None
        if not form.literal.strip():
            raise self.fail(key, f"{text!r} has no text of its own besides placeholders")
        if text != text.strip(" \t"):
            raise self.fail(key, f"{text!r} begins or ends with a blank: blanks between "
                            "commands are line.separator's")
        needed, allowed = placeholders(name)
        for field in sorted(needed - set(form.fields)):
            raise self.fail(key, f"{text!r} lacks {{{field}}}")
        for field in sorted(set(form.fields) - allowed):
            raise self.fail(key, f"{text!r}: this command takes no {{{field}}}")
        return text

    def error_form(self, value: Any, answer_end: str, reply_end: str) -> str:
        key = "reply.error"
        text = self.typed(key, value, str)
        if len(text) < 3 or text[0] == text[-1] or not all(ord(c) < 0x20 for c in
                                                           (text[0], text[-1])):
            raise self.fail(key, f"{text!r}: an error reply begins and ends with a control "
                            "character each, two different ones (BEL ... CR)")
        if text[0] in (answer_end, reply_end):
            raise self.fail(key, f"{text!r} begins with reply.answer_end or reply.end: it "
                            "could not be told from an answer")
        if any(not 0x20 <= ord(c) <= 0x7E for c in text[1:-1]):
            raise self.fail(key, f"{text!r}: between its first and last character an error "
                            "reply is printable ASCII")
        try:
            form = Form(text[1:-1], {"code": "[0-9]+"}, True)
        except ValueError as err:
            raise self.fail(key, f"{text!r}: {err}") from None
        if form.fields != ["code"]:
            raise self.fail(key, f"{text!r} lacks {{code}}")
        return text

    def bits(self, status: dict[str, Any], digits: int) -> dict[str, int]:
        bits: dict[str, int] = {}
        for name in STATUS_FLAGS:
            bit = self.whole(f"status.{name}", status[name], 0, 4 * digits - 1)
            if bit in bits.values():
                other = next(n for n, b in bits.items() if b == bit)
                raise self.fail(f"status.{name}", f"bit {bit} is also status.{other}")
            bits[name] = bit
        return bits

    def errors(self, digits: int) -> tuple[ErrorCode, ...]:
        table = self.data.get("errors")
        if not isinstance(table, dict):
            raise self.fail("errors", "missing: the table [errors] is needed" if table is None
                            else "is not a table")
        for name in REQUIRED_ERRORS:
            if name not in table:
                raise self.fail(f"errors.{name}", "missing: every one of "
                                f"{', '.join(REQUIRED_ERRORS)} is needed")
        codes: list[ErrorCode] = []
        for name, entry in table.items():
            key = f"errors.{name}"
            if not isinstance(entry, dict):
                raise self.fail(key, "is not a table of code, text and kind")
            for field in entry:
                if field not in _ERROR_KEYS:
                    raise self.fail(f"{key}.{field}", "unknown key; an error has code, text "
                                    "and kind")
            for field in _ERROR_KEYS:
                if field not in entry:
                    raise self.fail(f"{key}.{field}", "missing")
            code = self.whole(f"{key}.code", entry["code"], 0, 10 ** digits - 1)
            if any(e.code == code for e in codes):
                other = next(e.name for e in codes if e.code == code)
                raise self.fail(f"{key}.code", f"{code} is also the code of errors.{other}")
            text = self.typed(f"{key}.text", entry["text"], str)
            kind = self.typed(f"{key}.kind", entry["kind"], str)
            if kind not in ERROR_KINDS:
                raise self.fail(f"{key}.kind", f"{kind!r}: allowed is one of "
                                f"{', '.join(ERROR_KINDS)}")
            codes.append(ErrorCode(name, code, text, kind))
        return tuple(codes)


def _check_round_trips(dialect: PmacDialect, source: str) -> None:
    """Each command, alone and followed by any other (as the driver joins commands on a
    line, and queries on the state read), reads back as what it was written from."""
    names = list(COMMAND_KINDS)
    for name in names:
        for motor, value in ((2, -1.5), (12, 2000.0)):
            _round_trip(dialect, source, [make_command(name, motor, value)], "")
    joins = {dialect.table.separator, dialect.table.query_separator}
    for first, second in itertools.product(names, names):
        pair = [make_command(first, 2, -1.5), make_command(second, 3, 0.5)]
        for join in joins:
            _round_trip(dialect, source, pair, join)


def _round_trip(dialect: PmacDialect, source: str, commands: list, join: str) -> None:
    line = join.join(dialect.format(c) for c in commands)
    try:
        parsed = dialect.parse_line(line)
    except LineRefused:
        parsed = None
    if parsed == commands:
        return
    names = [form_name(c) for c in commands]
    written = " followed by ".join(f"commands.{n} = {dialect.table.forms[n]!r}" for n in names)
    if parsed is None:
        got = "does not read back at all"
    else:
        got = "reads back as " + (", ".join(f"{c} (commands.{form_name(c)})" for c in parsed)
                                  or "no command")
    raise DialectError(source, f"commands.{names[-1]}",
                       f"ambiguous: the line {line!r}, written by {written}, {got}")
