"""Where headd's log lines go and how they look: the one place logging is configured.

``headd run`` says one line for each thing the head does (docs/deployment.md, "The
journal"), at INFO; ``-v`` adds DEBUG. Under systemd, with stderr connected to the
journal (``JOURNAL_STREAM`` names stderr's device and inode, as systemd.exec(5) says to
check), each line starts with its syslog priority, ``<N>`` (sd-daemon(3)), and nothing
else: the journal has the time and ``headd[pid]`` already. On a terminal a line is
``headd: message``, with the level named from a warning up. Every other command logs
warnings only, as before, with the time and the logger's name.
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Mapping
from typing import TextIO

# Python's levels as syslog's priorities (sd-daemon(3): SD_CRIT "<2>" ... SD_DEBUG "<7>").
SYSLOG_PRIORITY = {logging.CRITICAL: 2, logging.ERROR: 3, logging.WARNING: 4,
                   logging.INFO: 6, logging.DEBUG: 7}
COMMAND_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"


def syslog_priority(levelno: int) -> int:
    """The syslog priority of a Python level (one in between takes the next one up)."""
    for level in sorted(SYSLOG_PRIORITY, reverse=True):
        if levelno >= level:
            return SYSLOG_PRIORITY[level]
    return SYSLOG_PRIORITY[logging.DEBUG]


def connected_to_journal(stream: TextIO, environ: Mapping[str, str] = os.environ) -> bool:
    """Whether ``stream`` is the journal's: systemd sets ``JOURNAL_STREAM=<dev>:<inode>``
    of the stream it connected, which a process started from the service (a shell, a
    pipe to a file) no longer writes to."""
    device, _, inode = environ.get("JOURNAL_STREAM", "").partition(":")
    try:
        stat = os.fstat(stream.fileno())
        return (int(device), int(inode)) == (stat.st_dev, stat.st_ino)
    except (ValueError, OSError, AttributeError):
        return False


class JournalFormatter(logging.Formatter):
    """``<N>message``; every line of a multi-line record (a traceback) is prefixed, or the
    journal would take its lines at the stream's default priority."""

    def format(self, record: logging.LogRecord) -> str:
        prefix = f"<{syslog_priority(record.levelno)}>"
        text = super().format(record)
        if record.levelno < logging.INFO:
            text = f"{record.name}: {text}"
        return "\n".join(prefix + line for line in text.splitlines() or [""])


class TerminalFormatter(logging.Formatter):
    """``headd: message``; ``headd: warning: message`` and up; with -v the debug lines
    name their logger."""

    def format(self, record: logging.LogRecord) -> str:
        text = super().format(record)
        if record.levelno >= logging.WARNING:
            return f"headd: {record.levelname.lower()}: {text}"
        if record.levelno < logging.INFO:
            return f"headd: debug: {record.name}: {text}"
        return f"headd: {text}"


def configure(daemon: bool, verbose: bool, stream: TextIO | None = None,
              environ: Mapping[str, str] = os.environ) -> None:
    """Logging for a command: the daemon's lines (``daemon``) at INFO, or warnings only;
    DEBUG with ``verbose``."""
    stream = stream if stream is not None else sys.stderr
    if daemon:
        handler = logging.StreamHandler(stream)
        handler.setFormatter(JournalFormatter() if connected_to_journal(stream, environ)
                             else TerminalFormatter())
        logging.basicConfig(level=logging.DEBUG if verbose else logging.WARNING,
                            handlers=[handler])
        # headd's own lines from INFO; other libraries' only from a warning, as before.
        logging.getLogger("headd").setLevel(logging.DEBUG if verbose else logging.INFO)
    else:
        logging.basicConfig(level=logging.DEBUG if verbose else logging.WARNING,
                            format=COMMAND_FORMAT, stream=stream)
    if not verbose:
        # pymodbus logs every unanswered request as an error; the driver raises it as one,
        # and the command says it in one line.
        logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
