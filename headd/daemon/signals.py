"""How ``headd run`` takes the signals a daemon may be sent.

A signal whose default would end the process must never end it with the axes moving.
Those that ask a process to end shut the daemon down as SIGTERM does (axes stopped,
STOPPING=1, exit 0): SIGTERM (systemd, kill), SIGINT (Ctrl-C), SIGHUP (the terminal went
away; headd has nothing to reload), SIGQUIT (Ctrl-\\), SIGXCPU (the soft CPU limit: the
kernel sends SIGKILL at the hard one, so stop while there is time) and SIGPWR (the power
is failing: stop the axes while they still have it). Those that mean nothing to headd —
SIGUSR1, SIGUSR2, the timer signals SIGALRM, SIGVTALRM and SIGPROF, SIGIO, SIGSTKFLT,
SIGXFSZ (a write over the file size limit then fails with EFBIG where it is made), the
terminal's job-control stops SIGTSTP (Ctrl-Z), SIGTTIN and SIGTTOU (a suspended daemon
would leave moving axes without supervision; SIGSTOP cannot be caught) and the real-time
signals — are logged and ignored. SIGPIPE stays ignored, as Python sets it: a
write to a closed pipe fails instead. SIGABRT (systemd's watchdog; faulthandler dumps the
threads first) and the faults (SIGSEGV, SIGBUS, SIGILL, SIGFPE, SIGSYS, SIGTRAP) keep
their default: after them the process cannot go on safely, and systemd restarts it.
"""

from __future__ import annotations

import logging
import math
import signal
import time
from collections.abc import Callable

log = logging.getLogger(__name__)

SHUTDOWN_SIGNALS = ("SIGTERM", "SIGINT", "SIGHUP", "SIGQUIT", "SIGXCPU", "SIGPWR")
IGNORED_SIGNALS = ("SIGUSR1", "SIGUSR2", "SIGALRM", "SIGVTALRM", "SIGPROF", "SIGIO",
                   "SIGSTKFLT", "SIGXFSZ", "SIGTSTP", "SIGTTIN", "SIGTTOU")
_EXPECTED = ("SIGTERM", "SIGINT")      # the usual ways to stop: not worth a warning


def _numbers(names: tuple[str, ...]) -> list[int]:
    """The signals of ``names`` this platform has."""
    return [getattr(signal, n) for n in names if hasattr(signal, n)]


def _ignored_numbers() -> list[int]:
    realtime = (list(range(signal.SIGRTMIN, signal.SIGRTMAX + 1))
                if hasattr(signal, "SIGRTMIN") else [])
    return _numbers(IGNORED_SIGNALS) + realtime


def signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"SIGRTMIN+{signum - signal.SIGRTMIN}"


def install(shutdown: Callable[[], None]) -> Callable[[], None]:
    """Install the handlers (from the main thread): the shutdown signals call
    ``shutdown``, the others are logged (at most once a second each) and ignored.
    Returns what to call once the daemon has stopped: from then on every one of these
    signals is ignored outright, so that one arriving while the interpreter finalises —
    when Python has put back the default handlers — cannot turn a clean exit into a
    death by signal."""
    last_logged: dict[int, float] = {}

    def first_in_a_second(signum: int) -> bool:
        now = time.monotonic()
        if now - last_logged.get(signum, -math.inf) < 1.0:
            return False
        last_logged[signum] = now
        return True

    def stop(signum: int, _frame: object) -> None:
        name = signal_name(signum)
        if first_in_a_second(signum):
            log.log(logging.INFO if name in _EXPECTED else logging.WARNING,
                    "%s: stopping the axes and shutting down", name)
        shutdown()

    def ignore(signum: int, _frame: object) -> None:
        if first_in_a_second(signum):
            log.warning("%s ignored (SIGTERM, SIGINT or SIGHUP stop headd)",
                        signal_name(signum))

    handled = _numbers(SHUTDOWN_SIGNALS) + _ignored_numbers()
    for signum in _numbers(SHUTDOWN_SIGNALS):
        signal.signal(signum, stop)
    for signum in _ignored_numbers():
        signal.signal(signum, ignore)

    def ignore_from_now_on() -> None:
        for signum in handled:
            signal.signal(signum, signal.SIG_IGN)
    return ignore_from_now_on
