"""Writing a configuration back as TOML (``headd config show``)."""

from __future__ import annotations

import json
from typing import Any


def to_toml(data: dict[str, Any]) -> str:
    """Write a config dictionary (scalars, and tables of scalars nested up to two deep)."""
    lines: list[str] = []

    def table(path: str, body: dict[str, Any]) -> None:
        scalars = {k: v for k, v in body.items() if not isinstance(v, dict)}
        if scalars or not body:
            lines.append(f"[{path}]")
            for k, v in scalars.items():
                lines.append(f"{k} = {toml_value(v)}")
            lines.append("")
        for k, v in body.items():
            if isinstance(v, dict):
                table(f"{path}.{k}", v)

    for name, body in data.items():
        table(name, body)
    return "\n".join(lines)


def toml_value(v: Any) -> str:
    """One value as TOML writes it."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)      # JSON string escapes are valid TOML basic strings
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")
