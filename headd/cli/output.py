"""How a command ends: a failure in one line on stderr, and a standard output that cannot be
written (the reader has gone, the disk is full) ending the command at once, without a
traceback."""

from __future__ import annotations

import logging
import os
import signal
import sys
from typing import Any

from headd.journal import connected_to_journal, syslog_priority

EXIT_FAILURE = 1
EXIT_CONFIG = 2
EXIT_READER_GONE = 128 + signal.SIGPIPE     # as if SIGPIPE had ended it, like any filter


def fail(command: str, message: str, code: int = EXIT_FAILURE) -> int:
    """Say why ``headd COMMAND`` failed, in one line on stderr (at the journal's priority
    err when stderr is the journal's, as the daemon's own lines have theirs); the exit
    code."""
    priority = (f"<{syslog_priority(logging.ERROR)}>" if connected_to_journal(sys.stderr)
                else "")
    print(f"{priority}headd {command}: {message}", file=sys.stderr)
    return code


class OutputError(Exception):
    """The standard output cannot be written: the reader has gone, or the disk is full."""

    def __init__(self, err: OSError) -> None:
        super().__init__(err.strerror or str(err))
        self.broken_pipe = isinstance(err, BrokenPipeError)


class GuardedStdout:
    """``sys.stdout`` while a command runs: a write or flush that fails raises
    :class:`OutputError` (on any thread), which :func:`headd.cli.main` turns into an exit
    at once."""

    def __init__(self, stream: Any) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except OSError as err:
            raise OutputError(err) from None

    def flush(self) -> None:
        try:
            self._stream.flush()
        except OSError as err:
            raise OutputError(err) from None

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


def guard_stdout() -> None:
    """Put :class:`GuardedStdout` around ``sys.stdout`` (once; not when fd 1 is closed)."""
    if sys.stdout is not None and not isinstance(sys.stdout, GuardedStdout):
        sys.stdout = GuardedStdout(sys.stdout)


def output_failed(command: str, err: OutputError) -> int:
    """End a command whose output cannot be written: silently when the reader has gone,
    else in one line. What is still buffered goes to /dev/null, so that the interpreter's
    own flush at exit does not fail (and print a traceback) once more."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.__stdout__.fileno())
        os.close(devnull)
    except (OSError, AttributeError, ValueError):
        pass
    if err.broken_pipe:
        return EXIT_READER_GONE
    return fail(command, f"cannot write the output: {err}")
