"""Where the commands' pictures go."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


def write_plot(path: str, write: Callable[[], Any]) -> tuple[str | None, str | None]:
    """``write()`` the figure unless ``path`` is 'none': (the path written, None), or
    (None, why not) — the results are still printed, and the command then fails."""
    from headd.pictures import ImageWriteError

    if path == "none":
        return None, None
    try:
        return str(write()), None
    except ImageWriteError as err:
        return None, str(err)
