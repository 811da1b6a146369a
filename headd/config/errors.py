"""The one error of a configuration, and how a value is shown in it."""

from __future__ import annotations

import json
from typing import Any


class ConfigError(ValueError):
    """An invalid configuration; ``key`` is the dotted key at fault."""

    def __init__(self, message: str, key: str | None = None, source: str | None = None) -> None:
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{message}")
        self.key = key


def show(value: Any, limit: int = 80) -> str:
    """A value as the file spelled it, cut short: an error message stays one line."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, str):
        text = json.dumps(value)
    elif isinstance(value, (int, float)):
        text = repr(value)
    elif isinstance(value, list):
        text = "[" + ", ".join(show(v, limit) for v in value[:4]) + (
            ", ...]" if len(value) > 4 else "]")
    elif isinstance(value, dict):
        text = "{...}" if value else "{}"
    else:
        text = repr(value)
    return text if len(text) <= limit else text[:limit - 4] + " ..."
