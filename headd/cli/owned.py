"""A client command that starts motion on the daemon (``move``, ``fixate``, ``home``,
``explore``) and its end when cut short: interrupted (SIGINT, SIGTERM, SIGHUP) or given
up waiting, it stops the job it started, and only that one, and says so.

Which job is its own: the daemon numbers its jobs in order and its ``status`` gives the
newest number (``last_job``) and the job queued or running. A command asks the status
before it sends; the job it started is then the daemon's job of its kind numbered after
that (``explore`` is told its job's number in the reply). The stop names that job
(``cmd/stop`` ``{"job": N}``), so that a job started meanwhile by another client is not
stopped. A move of another client that took over from this one's is numbered after it
too, and is stopped: the one case where more is stopped than the command started.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from headd.bus import BusError, Client
from headd.bus.messages import CommandError
from headd.cli.signals import Interrupted, stopping_on_signals

ASK_S = 2.0              # the status and the stop when cut short: the daemon answers at once


def newest_job(client: Client, timeout_s: float = ASK_S) -> int:
    """The number of the daemon's newest job (0: none yet); raises BusError when no daemon
    answers (the command would not reach it either)."""
    return int(client.call("status", timeout_s=timeout_s).get("last_job", 0))


def stop_own(client: Client, kind: str, after: int, job: int | None = None
             ) -> tuple[bool, str]:
    """Stop the daemon's ``kind`` job numbered after ``after`` (or job ``job``), if it is
    queued or running: whether the daemon answered, and what was done, in words."""
    try:
        current = client.call("status", timeout_s=ASK_S).get("job")
    except (BusError, CommandError) as err:
        return False, f"it does not answer status either ({err}): nothing stopped"
    if current is None:
        return True, "the daemon is idle: nothing left to stop"
    mine = current["id"] == job if job is not None else (current["kind"] == kind
                                                         and current["id"] > after)
    if not mine:
        return True, (f"the daemon runs {current['kind']} job {current['id']}, not one this "
                      "command started: not stopped")
    try:
        reply = client.call("stop", {"job": current["id"]}, timeout_s=ASK_S)
    except (BusError, CommandError) as err:
        return True, f"the stop of {kind} job {current['id']}, which it started, failed: {err}"
    if not reply.get("stopped"):
        return True, str(reply.get("note", "not stopped"))
    return True, f"stopped {kind} job {current['id']}, which this command started"


@contextmanager
def stopping_what_it_started(client: Client, kind: str, timeout_s: float,
                             job: Callable[[], int | None] = lambda: None) -> Iterator[None]:
    """Around a command that starts a ``kind`` job and waits for it up to ``timeout_s``:
    on a stop signal or a wait given up (BusError) the job it started is stopped, and that
    said (on stderr for a signal, in the error otherwise). ``job`` gives the job's number
    once it is known. No daemon answering the status first, the command is not sent."""
    try:
        after = newest_job(client)
    except BusError as err:
        raise BusError(f"{err}: {kind} not sent") from None
    try:
        with stopping_on_signals():
            yield
    except Interrupted:
        print(f"headd {kind}: {stop_own(client, kind, after, job())[1]}", file=sys.stderr)
        raise
    except BusError as err:
        answered, done = stop_own(client, kind, after, job())
        if answered:
            raise BusError(f"the daemon did not answer {kind} within {timeout_s:g} s, though "
                           f"it answers its status: {done}") from None
        raise BusError(f"{err}; {done}") from None


def call_stopping_on_end(client: Client, command: str, payload: dict[str, Any] | None,
                         timeout_s: float) -> dict[str, Any]:
    """``client.call`` of a command that starts motion, stopping it if cut short."""
    with stopping_what_it_started(client, command, timeout_s):
        return client.call(command, payload, timeout_s=timeout_s)
    raise AssertionError("unreachable")         # the context manager re-raises
