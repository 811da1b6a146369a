"""Writing a picture where the user asked: every writer of a PNG goes through here, so
that none claims a file it did not write."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:    # OpenCV loads when writing: every failing command names ImageWriteError
    import numpy as np


class ImageWriteError(Exception):
    """A figure could not be written; the message names the path and why."""


def ensure_directory(path: str | Path) -> Path:
    """``path`` as a directory (made if missing), or an ImageWriteError saying why not."""
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ImageWriteError(f"cannot make directory {out}: {err.strerror or err}") from None
    return out


def write_image(path: str | Path, image: np.ndarray) -> Path:
    """Write ``image`` in the format of the path's extension (PNG without one), whole or
    not at all: encoded first, then written to a temporary file that is renamed into
    place, so that a failure — a missing directory, a full or read-only disk — is an
    ImageWriteError naming the path and the reason, and leaves no file behind.
    (``cv2.imwrite`` only says False.)"""
    import cv2

    out = Path(path)
    ext = out.suffix.lower() or ".png"
    try:
        ok, data = cv2.imencode(ext, image)
    except cv2.error:
        ok = False
    if not ok:
        raise ImageWriteError(f"cannot write {out}: OpenCV has no {ext} writer (use .png)")
    tmp = out.with_name(f".{out.name}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data.tobytes())
        os.replace(tmp, out)
    except OSError as err:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise ImageWriteError(f"cannot write {out}: {err.strerror or err}") from None
    return out
