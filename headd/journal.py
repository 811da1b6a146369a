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

import atexit
import logging
import logging.handlers
import os
import queue
import sys
from collections.abc import Mapping
from typing import TextIO

# Python's levels as syslog's priorities (sd-daemon(3): SD_CRIT "<2>" ... SD_DEBUG "<7>").
SYSLOG_PRIORITY = {logging.CRITICAL: 2, logging.ERROR: 3, logging.WARNING: 4,
                   logging.INFO: 6, logging.DEBUG: 7}
COMMAND_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"
LOG_QUEUE = 10_000        # records waiting for stderr before the newest are dropped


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


class Unblocking(logging.handlers.QueueHandler):
    """Hands each record to a thread of its own that writes it: the daemon logs from its
    control thread and Zenoh's, which a slow stderr (a journal that lags, a pipe nobody
    reads) must never hold up. A full queue drops the record, counted, and says so in the
    next line it writes."""

    def __init__(self, writer: logging.Handler, capacity: int = LOG_QUEUE) -> None:
        super().__init__(queue.Queue(capacity))
        self.dropped = 0
        self.listener = logging.handlers.QueueListener(self.queue, _Counted(self, writer))
        self.listener.start()
        atexit.register(self.listener.stop)      # what is queued is written before exit

    def prepare(self, record: logging.LogRecord) -> logging.LogRecord:
        record.msg, record.args = record.getMessage(), None    # as it read when logged
        return record

    def enqueue(self, record: logging.LogRecord) -> None:
        try:
            self.queue.put_nowait(record)
        except queue.Full:
            self.dropped += 1


class _Counted(logging.Handler):
    """The writer of :class:`Unblocking`'s records, telling of any it had to drop."""

    def __init__(self, source: Unblocking, writer: logging.Handler) -> None:
        super().__init__()
        self.source, self.writer, self.told = source, writer, 0

    def handle(self, record: logging.LogRecord) -> bool:
        dropped = self.source.dropped
        if dropped > self.told:
            note = logging.makeLogRecord({"name": "headd.journal", "levelno": logging.WARNING,
                                          "levelname": "WARNING",
                                          "msg": f"{dropped - self.told} log lines dropped: "
                                                 "stderr did not keep up"})
            self.told = dropped
            self.writer.handle(note)
        return bool(self.writer.handle(record))


def configure(daemon: bool, verbose: bool, stream: TextIO | None = None,
              environ: Mapping[str, str] = os.environ) -> None:
    """Logging for a command: the daemon's lines (``daemon``) at INFO, or warnings only;
    DEBUG with ``verbose``."""
    stream = stream if stream is not None else sys.stderr
    if daemon:
        writer = logging.StreamHandler(stream)
        writer.setFormatter(JournalFormatter() if connected_to_journal(stream, environ)
                            else TerminalFormatter())
        logging.basicConfig(level=logging.DEBUG if verbose else logging.WARNING,
                            handlers=[Unblocking(writer)])
        # headd's own lines from INFO; other libraries' only from a warning, as before.
        logging.getLogger("headd").setLevel(logging.DEBUG if verbose else logging.INFO)
    else:
        logging.basicConfig(level=logging.DEBUG if verbose else logging.WARNING,
                            format=COMMAND_FORMAT, stream=stream)
    if not verbose:
        # pymodbus logs every unanswered request as an error; the driver raises it as one,
        # and the command says it in one line.
        logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
