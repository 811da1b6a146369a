"""The field machinery: a section is a frozen dataclass whose fields are its keys.

Each key is declared once, with :func:`setting`: its default, its help text and what is
allowed (choices, a range, a pattern, limits on a list or a string). Its type is the
field's annotation — ``int``, ``float``, ``str``, ``bool``, ``tuple[T, ...]`` (a TOML
array) or ``tuple[T, T]`` (an array of exactly that many) — and ``X | None`` with the
default None means "derived": from the head model preset, or from another key. Validation
(:func:`section_values`), ``headd config show`` (:func:`section_dict`) and the reference
(``docs/config.md``) all read these fields.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import types
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from typing import Any, Union, get_args, get_origin, get_type_hints

from headd.config.errors import ConfigError, show

_SETTING = "headd.setting"          # the dataclass field's metadata key


@dataclass(frozen=True)
class Setting:
    """One key: its help text and what it allows. ``kind``, ``item``, ``length`` and
    ``default`` come from the dataclass field (:func:`settings_of`)."""

    doc: str
    kind: type = str               # int, float, str, bool or list (of ``item``)
    default: Any = None
    choices: tuple[Any, ...] | None = None
    low: float | None = None       # inclusive bounds unless *_open (for a list: its items)
    high: float | None = None
    low_open: bool = False
    min_abs: float | None = None   # a number's smallest magnitude (for a signed scale)
    pattern: str | None = None     # the whole string must match
    item: type | None = None       # a list's item type
    length: int | None = None      # a list's exact length
    max_items: int | None = None   # a list's longest length
    max_len: int = 4096            # a string's longest length (PATH_MAX)
    # A string's own check beyond the pattern: why it is not allowed, or None; ``what``
    # says what is allowed instead of the pattern.
    check: Callable[[str], str | None] | None = None
    what: str | None = None
    derived: str | None = None     # where a default of None comes from, for the reference

    def item_setting(self) -> Setting:
        """The setting each item of a list is checked against."""
        return Setting("", self.item or str, low=self.low, high=self.high,
                       low_open=self.low_open, min_abs=self.min_abs, pattern=self.pattern,
                       max_len=self.max_len, check=self.check, what=self.what)

    def allowed(self) -> str:
        """What is allowed, in the words of every error about this key."""
        if self.kind is list:
            if self.length:
                count = f"{self.length} items"
            elif self.max_items is not None:
                count = f"at most {self.max_items} items"
            else:
                count = "items"
            return f"a list of {count}, each {self.item_setting().allowed()}"
        if self.choices is not None:
            return "one of " + ", ".join(json.dumps(c) for c in self.choices)
        lo = "-inf" if self.low is None else f"{self.low:g}"
        hi = "inf" if self.high is None else f"{self.high:g}"
        if self.kind in (int, float):
            name = "an integer" if self.kind is int else "a number"
            text = f"{name} in {'(' if self.low_open else '['}{lo}, {hi}]"
            if self.min_abs is not None:
                text += f", at least {self.min_abs:g} in magnitude"
            return text
        if self.what:
            return self.what
        if self.pattern:
            return f"a string matching {self.pattern}"
        if self.kind is str:
            return f"a string of at most {self.max_len} printable characters"
        return "true or false"


def setting(default: Any, doc: str, **rules: Any) -> Any:
    """A key of a section: a dataclass field with ``default``, whose metadata holds its
    help text and ``rules`` (the other fields of :class:`Setting`)."""
    if isinstance(default, list):
        raise TypeError("a list default is shared between instances: give a tuple")
    return dataclasses.field(default=default, metadata={_SETTING: Setting(doc, **rules)})


def _kind(hint: Any) -> tuple[type, type | None, int | None]:
    """(kind, item, length) of a field's annotation; ``X | None`` is X."""
    if isinstance(hint, types.UnionType) or get_origin(hint) is Union:
        (hint,) = [a for a in get_args(hint) if a is not type(None)]
    if get_origin(hint) is tuple:
        args = get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            return list, args[0], None
        if len(set(args)) != 1:
            raise TypeError(f"a tuple key has items of one type, not {hint}")
        return list, args[0], len(args)
    if hint not in (int, float, str, bool):
        raise TypeError(f"a key is int, float, str, bool or a tuple of them, not {hint}")
    return hint, None, None


@cache
def settings_of(section: type) -> dict[str, Setting]:
    """The keys of a section dataclass, in order, each with its kind and default."""
    hints = get_type_hints(section)
    out: dict[str, Setting] = {}
    for f in dataclasses.fields(section):
        kind, item, length = _kind(hints[f.name])
        out[f.name] = dataclasses.replace(f.metadata[_SETTING], kind=kind, item=item,
                                          length=length, default=f.default)
    return out


def section_values(data: dict[str, Any], name: str, settings: dict[str, Setting],
                   source: str, label: str | None = None) -> dict[str, Any]:
    """The checked values of table ``name`` of ``data``, a default for each key it leaves
    out; lists become tuples. ``label`` is the table's name in messages."""
    label = label or name
    raw = data.get(name, {})
    if not isinstance(raw, dict):
        raise ConfigError(f"{label} must be a table [{label}], not {show(raw)}", key=label,
                          source=source)
    for key in raw:
        if key not in settings:
            raise ConfigError(f"unknown key {label}.{key}; allowed keys in [{label}]: "
                              f"{', '.join(settings)}", key=f"{label}.{key}", source=source)
    values = {key: (check_value(f"{label}.{key}", raw[key], s, source) if key in raw
                    else s.default)
              for key, s in settings.items()}
    return {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}


def check_value(key: str, value: Any, s: Setting, source: str) -> Any:
    """``value`` of ``key`` if ``s`` allows it (an int given for a float as a float),
    else a ConfigError naming the key, the value and what is allowed."""
    given = value

    def bad(why: str = "") -> ConfigError:
        return ConfigError(f"{key} = {show(given)}{why}: allowed is {s.allowed()}",
                           key=key, source=source)

    if s.kind is list:
        if not isinstance(value, list) or (s.length is not None and len(value) != s.length):
            raise bad()
        if s.max_items is not None and len(value) > s.max_items:
            raise bad(f" ({len(value)} items)")
        item = s.item_setting()
        return [check_value(f"{key}[{i}]", v, item, source) for i, v in enumerate(value)]
    if s.kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad()
        value = float(value)
        if not math.isfinite(value):
            raise bad()
    elif s.kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad()
    elif not isinstance(value, s.kind):
        raise bad()
    if s.choices is not None and value not in s.choices:
        raise bad()
    if s.low is not None and (value < s.low or (s.low_open and value == s.low)):
        raise bad()
    if s.high is not None and value > s.high:
        raise bad()
    if s.min_abs is not None and abs(value) < s.min_abs:
        raise bad()
    if isinstance(value, str):
        _check_string(value, s, bad)
    return value


def _check_string(value: str, s: Setting, bad: Callable[[str], ConfigError]) -> None:
    if len(value) > s.max_len:
        raise bad(f" ({len(value)} characters)")
    if not value.isprintable():
        raise bad(" (a control character)")
    # fullmatch: re.match's $ would let a trailing newline through.
    if s.pattern is not None and not re.fullmatch(s.pattern, value):
        raise bad("")
    if s.check is not None and (why := s.check(value)) is not None:
        raise bad(f": {why}")


def section_dict(section: type, values: Any) -> dict[str, Any]:
    """The keys of ``section`` read from ``values`` (a section, or the part of the head
    model holding them), as TOML holds them: tuples as lists, and a key whose value is
    None (a camera control left to the camera) left out, as TOML has no null."""
    return {key: list(v) if isinstance(v, tuple) else v for key in settings_of(section)
            if (v := getattr(values, key)) is not None}
