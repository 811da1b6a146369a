"""Loading a dialect table (headd/drivers/dialect.py): a lab's file in place of the built-in
one is used as it says, and a file that cannot be used is refused when it loads, naming
the file and the key."""

from __future__ import annotations

import pytest

from headd.drivers.dialect import DialectError, parse_dialect
from headd.drivers.errors import FaultError
from headd.drivers.pmac import Kill
from tests.conftest import BUILTIN_DIALECT_FILE

BUILTIN_TEXT = BUILTIN_DIALECT_FILE.read_text(encoding="utf-8")


def changed(*changes: tuple[str, str]) -> str:
    """The built-in table's text with each (old, new) made; each old text is in it once."""
    text = BUILTIN_TEXT
    for old, new in changes:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    return text


def test_a_lab_may_add_error_codes_and_rename_forms():
    text = changed(('kill = "K"', 'kill = "OFF"'),
                   ("[errors]\n", '[errors]\nlost_encoder = { code = 21, text = "encoder lost", '
                    'kind = "fault" }\n'))
    dialect = parse_dialect(text, "lab.toml")
    assert dialect.format(Kill(2)) == "#2OFF" and dialect.parse_line("#2off") == [Kill(2)]
    assert dialect.error_class(21) is FaultError and dialect.error_text(21) == "encoder lost"
    assert dialect.source == "lab.toml"


# Each bad table: the change to the built-in text, the key refused and words of the reason.
BAD = [
    pytest.param([("[line]\n", "[motors]\nx = 1\n\n[line]\n")], "motors", "unknown key",
                 id="unknown-table"),
    pytest.param([('reset = "$$$"', 'reset = "$$$"\nspeed = "S"')], "commands.speed",
                 "unknown key", id="unknown-command"),
    pytest.param([("case_sensitive = false", "case_sensitive = false\nbaud = 9600")],
                 "line.baud", "unknown key", id="unknown-key"),
    pytest.param([('home = "HM"', "")], "commands.home", "missing command", id="missing-command"),
    pytest.param([('[status]\n', '[state]\n')], "state", "unknown key", id="renamed-table"),
    pytest.param([("number = '[-+]?(?:\\d+\\.?\\d*|\\.\\d+)'", "number = '[-+]?(?:\\d+'")],
                 "reply.number", "does not compile", id="pattern-does-not-compile"),
    pytest.param([("number = '[-+]?(?:\\d+\\.?\\d*|\\.\\d+)'",
                   "number = '(?P<motor>[-+]?(?:\\d+\\.?\\d*|\\.\\d+))'")],
                 "reply.number", "cannot be a command's {value}",
                 id="pattern-that-cannot-be-a-value"),
    pytest.param([("number = '[-+]?(?:\\d+\\.?\\d*|\\.\\d+)'", "number = '-?[0-9]+'")],
                 "reply.number", "does not read '0.5'", id="pattern-misses-decimals"),
    pytest.param([('kill = "K"', 'kill = "HM"')], "commands.kill",
                 "ambiguous: the line '#2HM', written by commands.kill = 'HM', reads back as "
                 "Home(motor=2) (commands.home)", id="two-commands-one-form"),
    pytest.param([('type = "TYPE"', 'type = "T"'), ('reset = "$$$"', 'reset = "TT"')],
                 "commands.type", "ambiguous", id="ambiguous-when-joined"),
    pytest.param([('address = "#{motor}"', 'address = "#{motor} "')], "commands.address",
                 "ends with a blank", id="form-ending-in-a-blank"),
    pytest.param([('jog_to = "J={value}"', 'jog_to = "J={counts}"')], "commands.jog_to",
                 "{counts} is not a placeholder", id="unknown-placeholder"),
    pytest.param([('jog_to = "J={value}"', 'jog_to = "J="')], "commands.jog_to",
                 "lacks {value}", id="missing-placeholder"),
    pytest.param([('type = "TYPE"', 'type = "TYPE{motor}"')], "commands.type",
                 "takes no {motor}", id="placeholder-not-taken"),
    pytest.param([('jog_to = "J={value}"', 'jog_to = "J={value:08f}"')], "commands.jog_to",
                 "is not a placeholder", id="format-spec"),
    pytest.param([('jog_stop = "J/"', 'jog_stop = "{motor}"')], "commands.jog_stop",
                 "no text of its own", id="form-without-text"),
    pytest.param([('end = "\\r"              # ends', 'end = "ab"  # ends')], "line.end",
                 "not one control character", id="line-end-not-a-control-character"),
    pytest.param([('end = "\\u0006"', 'end = "\\r"')], "reply.end",
                 "same character as reply.answer_end", id="reply-ends-alike"),
    pytest.param([('error = "\\u0007ERR{code}\\r"', 'error = "\\u0007ERR\\r"')], "reply.error",
                 "lacks {code}", id="error-without-code"),
    pytest.param([('error = "\\u0007ERR{code}\\r"', 'error = "ERR{code}\\r"')], "reply.error",
                 "control character", id="error-starting-printable"),
    pytest.param([('code_digits = 3', 'code_digits = "3"')], "reply.code_digits",
                 "not a whole number", id="wrong-type"),
    pytest.param([("separator = \" \"", "separator = \";\"")], "line.separator",
                 "only blanks", id="separator-not-blank"),
    pytest.param([("in_position = 0", "in_position = 2")], "status.in_position",
                 "also status.fatal_following_error", id="status-bit-twice"),
    pytest.param([("activated = 47", "activated = 48")], "status.activated", "outside 0-47",
                 id="status-bit-beyond-the-status"),
    pytest.param([("code = 12,", "code = 11,")], "errors.open_loop.code",
                 "also the code of errors.move_not_finished", id="error-code-twice"),
    pytest.param([('not_activated = { code = 13, text = "motor not activated", '
                   'kind = "not_configured" }', "")], "errors.not_activated", "missing",
                 id="error-missing"),
    pytest.param([('kind = "not_configured"', 'kind = "fatal"')], "errors.not_activated.kind",
                 "allowed is one of protocol, fault, not_configured", id="error-kind"),
    pytest.param([('kind = "not_configured"', 'kind = "not_configured", retry = true')],
                 "errors.not_activated.retry", "unknown key", id="error-unknown-key"),
]


@pytest.mark.parametrize("changes,key,why", BAD)
def test_a_bad_table_is_refused_naming_the_file_and_the_key(changes, key, why):
    with pytest.raises(DialectError) as refused:
        parse_dialect(changed(*changes), "lab.toml")
    assert refused.value.key == key
    assert str(refused.value).startswith(f"lab.toml: {key}: ")
    assert why in str(refused.value)


def test_a_file_that_is_not_toml_is_refused_naming_it():
    with pytest.raises(DialectError, match=r"^lab\.toml: not valid TOML"):
        parse_dialect("[line\n", "lab.toml")
