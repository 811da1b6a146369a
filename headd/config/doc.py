"""The reference of every key, ``docs/config.md``, made from the section dataclasses:
``headd config doc > docs/config.md`` regenerates it, and a test keeps it current."""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

from headd.config.fields import Setting, settings_of
from headd.config.sections import SECTIONS, AxisSection, axis_settings
from headd.config.toml import toml_value
from headd.drivers.model import AXIS_NAMES, HEAD_MODEL_ALIASES, HEAD_MODELS

_INTRO = """\
<!-- Generated from headd/config/sections.py by `headd config doc > docs/config.md`: do not
     edit it here (tests/headd/test_config.py checks that it is current). -->

# The configuration file

headd reads one TOML file, `headd run --config FILE`; without one it runs the built-in
simulator. A key a file leaves out takes its default; those of `[geometry]`, `[camera]`
and `[axes.<name>]` are the head model preset's (`head.model`; see
[Presets](#presets)). `headd config check FILE` validates a file, `headd config show
[--config FILE]` prints every effective value. An error names the key, the value and what
is allowed, in the words of the "allowed" column; the rules between keys are given with
each table.
"""

_TYPE = {int: "integer", float: "number", str: "string", bool: "boolean"}


def _md(text: str) -> str:
    """Plain text in Markdown (a table cell too): its markup characters escaped."""
    for char in "\\`*<|":
        text = text.replace(char, "\\" + char)
    return text


def _type(s: Setting) -> str:
    if s.kind is not list:
        return _TYPE[s.kind]
    count = f"{s.length} " if s.length else ""
    return f"array of {count}{_TYPE[s.item or str]}s"


def _default(s: Setting) -> str:
    if s.default is None:
        return _md(s.derived or "none")
    return f"`{toml_value(s.default)}`"


def _allowed(key: str, s: Setting, table: str, names: Mapping[str, tuple[str, ...]]) -> str:
    """What is allowed; for a name another table registers, those names; for an axis, each
    distinct range with the axes it is for."""
    if f"{table}.{key}" in names:
        return _md(replace(s, choices=names[f"{table}.{key}"]).allowed())
    if table != "axes.<name>":
        return _md(s.allowed())
    by_text: dict[str, list[str]] = {}
    for name in AXIS_NAMES:
        by_text.setdefault(axis_settings(name)[key].allowed(), []).append(name)
    if len(by_text) == 1:
        return _md(next(iter(by_text)))
    return "; ".join(f"{_md(text)} ({', '.join(names)})" for text, names in by_text.items())


def _table(table: str, section: type, names: Mapping[str, tuple[str, ...]]) -> list[str]:
    intro = " ".join(inspect.cleandoc(section.__doc__ or "").split())
    lines = [f"## {_md(f'[{table}]')}", "", _md(intro),
             "", "| key | type | default | allowed | meaning |", "| --- | --- | --- | --- | --- |"]
    for key, s in settings_of(section).items():
        lines.append(f"| `{key}` | {_type(s)} | {_default(s)} | {_allowed(key, s, table, names)} "
                     f"| {_md(s.doc)} |")
    return [*lines, ""]


def _preset_rows() -> list[list[Any]]:
    """(key, value of each preset) for every key a preset gives."""
    rows: list[list[Any]] = []
    for table, section in SECTIONS.items():
        part = getattr(section, "PRESET_PART", None)
        if part:
            rows += [[f"{table}.{key}", *(getattr(getattr(m, part), key)
                                          for m in HEAD_MODELS.values())]
                     for key in settings_of(section)]
    for name in AXIS_NAMES:
        rows += [[f"axes.{name}.{key}", *(getattr(m.axes[name], key)
                                          for m in HEAD_MODELS.values())]
                 for key in settings_of(AxisSection)]
    return rows


def _presets() -> list[str]:
    aliases = "".join(f" (`{alias}` is an older name of `{name}`)"
                      for alias, name in HEAD_MODEL_ALIASES.items())
    lines = ["## Presets", "", f"The values `head.model` gives the keys a file leaves out"
             f"{aliases}:", ""]
    lines += [f"- `{name}`: {_md(m.description)}" for name, m in HEAD_MODELS.items()]
    lines += ["", "| key | " + " | ".join(f"`{n}`" for n in HEAD_MODELS) + " |",
              "| --- |" + " --- |" * len(HEAD_MODELS)]
    lines += [f"| `{key}` | " + " | ".join(f"`{toml_value(v)}`" for v in values) + " |"
              for key, *values in _preset_rows()]
    return [*lines, ""]


def config_markdown(names: Mapping[str, tuple[str, ...]]) -> str:
    """``docs/config.md``: every table and key with its type, default, allowed values and
    meaning, then the presets' values. ``names``: the names a key that names another
    table's entry may take, by ``table.key`` (``headd.backends.assembly_names``: the config
    does not import those tables)."""
    lines = [_INTRO]
    for table, section in SECTIONS.items():
        lines += _table(table, section, names)
    lines += _table("axes.<name>", AxisSection, names)
    lines += _presets()
    return "\n".join(lines)
