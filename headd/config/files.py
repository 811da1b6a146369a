"""Reading the files a configuration names: the config itself, users and passwords, the
TRC controller's dialect.

Each is a regular file of UTF-8 text of at most :data:`MAX_FILE_BYTES`: a FIFO, a device
or a directory is refused, not read (nor waited on). So are the other files headd reads
(calibration and poses files, bags: :func:`open_regular_file`).
"""

from __future__ import annotations

import errno
import os
import stat
import tomllib
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO

from headd.config.errors import ConfigError, show

if TYPE_CHECKING:
    from headd.drivers.pmac import PmacDialect

MAX_FILE_BYTES = 1 << 20      # a config, users or password file is a few kB at most


def open_regular_file(path: str | Path) -> BinaryIO:
    """``path`` opened for reading in binary if it is a regular file. Anything else is an
    OSError whose ``strerror`` says what it is — never a wait on a FIFO without a writer,
    nor an endless read of a device such as ``/dev/zero``."""
    try:
        # Non-blocking, so that opening a FIFO does not wait for a writer.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY)
    except ValueError:
        raise OSError(errno.EINVAL, "the path holds a NUL byte") from None
    try:
        mode = os.fstat(fd).st_mode
    except OSError:
        os.close(fd)
        raise
    if not stat.S_ISREG(mode):
        os.close(fd)
        kind = ("a directory" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode)
                else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
                else "a socket" if stat.S_ISSOCK(mode) else "special")
        raise OSError(errno.EINVAL, f"it is {kind}, not a regular file")
    return os.fdopen(fd, "rb")


def too_large(limit: int) -> OSError:
    """The error of a file over ``limit`` bytes."""
    return OSError(errno.EFBIG, f"it is larger than {limit // 1024} KiB (the wrong file?)")


def read_text_file(path: str | Path, limit: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text of a regular file (:func:`open_regular_file`) of at most ``limit``
    bytes, or an OSError saying why not; bad bytes are a UnicodeDecodeError."""
    with open_regular_file(path) as f:
        raw = f.read(limit + 1)
    if len(raw) > limit:
        raise too_large(limit)
    return raw.decode("utf-8")


def bad_byte(err: UnicodeDecodeError) -> str:
    """Where the text stopped being UTF-8: the byte and its line."""
    line = err.object[:err.start].count(b"\n") + 1
    return f"byte 0x{err.object[err.start]:02x} on line {line}"


def read_secret(path: str, what: str) -> str:
    """The first line of a secret file (a password), or a ConfigError naming ``what``
    (the config key or option that gave the path) and why it could not be read."""
    try:
        return read_text_file(path).strip()
    except OSError as err:
        raise ConfigError(f"cannot read {what} {path}: {err.strerror or err}") from err
    except UnicodeDecodeError as err:
        raise ConfigError(f"cannot read {what} {path}: not UTF-8 text ({bad_byte(err)})"
                          ) from None


def read_users(path: str) -> list[str]:
    """The user names of a Zenoh user/password dictionary (``user:password`` lines)."""
    text = read_text_file(path)
    return [line.split(":", 1)[0].strip() for line in text.splitlines()
            if line.strip() and ":" in line]


def read_toml(path: str | Path) -> dict[str, Any]:
    """The parsed TOML document of a config file, or a ConfigError naming the file."""
    p = Path(path)
    try:
        text = read_text_file(p)
    except OSError as err:
        raise ConfigError(f"cannot read config file: {err.strerror or err}",
                          source=str(p)) from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"not UTF-8 text: {bad_byte(err)}", source=str(p)) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"not valid TOML: {err}", source=str(p)) from err
    except RecursionError:
        raise ConfigError("not a config file: its arrays or tables are nested too deeply",
                          source=str(p)) from None


def read_dialect(path: str, what: str, source: str | None = None) -> PmacDialect:
    """The TRC controller's dialect in file ``path``, given as ``what`` (``motion.dialect``
    of the config ``source``, or an option), checked whole; or a ConfigError that names
    ``what``, the file and the key of it at fault."""
    from headd.drivers.dialect import DialectError, parse_dialect

    try:
        text = read_text_file(path)
    except OSError as err:
        raise ConfigError(f"cannot read {what} {path}: {err.strerror or err}", key=what,
                          source=source) from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"cannot read {what} {path}: not UTF-8 text ({bad_byte(err)})",
                          key=what, source=source) from None
    try:
        return parse_dialect(text, path)
    except DialectError as err:
        raise ConfigError(f"{what} = {show(path)}: {err}", key=what, source=source) from None
