"""How a command that moves the head ends on a signal: inside :func:`stopping_on_signals`
SIGINT, SIGTERM and SIGHUP raise :class:`Interrupted` on the main thread, so that the
command's own ``finally`` blocks stop the axes, where by default SIGTERM and SIGHUP would
end the process with the axes as they were. :func:`headd.cli.main` then exits with
128 + the signal's number, as a shell reports a death by that signal (130, 143, 129)."""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class Interrupted(BaseException):
    """A stop signal arrived. A BaseException, as KeyboardInterrupt is: no ``except
    Exception`` on the way out takes it for an error to handle and go on."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(f"interrupted by {signal.Signals(signum).name}")

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


@contextmanager
def stopping_on_signals() -> Iterator[None]:
    """The first of STOP_SIGNALS raises Interrupted; any after it are let by, so that a
    second Ctrl-C (or a SIGTERM after it) cannot cut short the stop the first began. The
    handlers before are put back at the end."""
    arrived: list[int] = []

    def interrupt(signum: int, _frame: Any) -> None:
        if arrived:
            return
        arrived.append(signum)
        raise Interrupted(signum)

    previous = {sig: signal.signal(sig, interrupt) for sig in STOP_SIGNALS}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, signal.SIG_DFL if handler is None else handler)
