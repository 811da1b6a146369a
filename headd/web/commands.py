"""A page's commands on their way to the daemon, bounded, with a stop that waits for
nothing.

A stop goes on the :class:`StopLine`, a thread of its own that carries nothing else: it
is sent at once, whatever the pages have in flight. Stops asked while one is on its way
are joined into the next one (sent as soon as that one is answered), and each is
answered with its reply: a page flooding stops puts at most two on the bus, and another
page's stop waits at most for one stop's round trip. Every other command runs on a
worker thread (a fixate waits for its convergence) with at most :data:`MAX_IN_FLIGHT`
of a page's at a time; beyond that, and for a page that has not logged in, a command is
refused at once with the reason. A page's socket is not read further while
:data:`MAX_OUTSTANDING` of its commands are unanswered or their replies unsent (a page
that sends without reading holds only itself up, and its memory stays bounded); a
reply is never dropped.
"""

from __future__ import annotations

import asyncio
import json
import math
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Protocol

from aiohttp import WSMessage, WSMsgType

from headd.web.hub import PageSender

MAX_IN_FLIGHT = 4         # a page's commands awaiting the daemon's reply (a stop aside)
MAX_OUTSTANDING = 32      # a page's commands unanswered or replies unsent: then not read
EXAMPLE = '{"command": "stop", "id": 1}'


class RequestError(ValueError):
    """A page's request that is not sent, and why."""


def _finite(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise RequestError(f"{text[:40]} is not a finite number")
    return value


def _constant(name: str) -> float:
    raise RequestError(f"{name} is not a finite number")


def parse_request(message: WSMessage) -> dict[str, Any]:
    """The page's websocket ``message`` as a command request (a JSON object of finite
    numbers), or :class:`RequestError` saying why it is not one."""
    if message.type != WSMsgType.TEXT:
        raise RequestError(f"a {message.type.name.lower()} message; a command is a JSON "
                           f"text such as {EXAMPLE}")
    try:
        request = json.loads(message.data, parse_float=_finite, parse_constant=_constant)
    except RecursionError:
        raise RequestError(f"nested too deep; a command is a JSON object such as {EXAMPLE}"
                           ) from None
    except RequestError:
        raise
    except ValueError as err:
        raise RequestError(f"not JSON ({str(err)[:60]}); a command is a JSON object such "
                           f"as {EXAMPLE}") from None
    if not isinstance(request, dict):
        raise RequestError(f"a JSON {type(request).__name__}, not an object such as {EXAMPLE}")
    return request


class Daemon(Protocol):
    """What the page's commands need of the bridge to the daemon."""

    workers: ThreadPoolExecutor
    stops: StopLine

    def command(self, request: dict[str, Any]) -> dict[str, Any]: ...

    def image_rate(self, page: PageSender, request: dict[str, Any]) -> dict[str, Any]: ...


class StopLine:
    """Every page's stops, on a thread of their own: ``send()`` (blocking: the daemon's
    stop, as ``{"ok": ..., "reply" or "error": ...}``) is called at once for a stop
    asked while none is on its way, else once more as soon as that one is answered, for
    all the stops asked meanwhile."""

    def __init__(self, send: Callable[[], dict[str, Any]]) -> None:
        self._send = send
        self._thread = ThreadPoolExecutor(max_workers=1, thread_name_prefix="headd-web-stop")
        self._next: asyncio.Future[dict[str, Any]] | None = None   # asked, not yet sent
        self._on_its_way = False

    def request(self) -> asyncio.Future[dict[str, Any]]:
        """A stop: its outcome, once the daemon has answered a stop sent after this."""
        future = self._next
        if future is None:
            future = self._next = asyncio.get_running_loop().create_future()
            if not self._on_its_way:
                self._dispatch()
        return future

    def _dispatch(self) -> None:
        future, self._next = self._next, None
        assert future is not None
        self._on_its_way = True
        loop = asyncio.get_running_loop()

        def answered(done: asyncio.Future[dict[str, Any]]) -> None:
            self._on_its_way = False
            if not future.done():
                future.set_result(done.result() if done.exception() is None
                                  else {"ok": False, "error": str(done.exception())})
            if self._next is not None:
                self._dispatch()
        loop.run_in_executor(self._thread, self._send).add_done_callback(answered)

    def close(self) -> None:
        self._thread.shutdown(wait=False, cancel_futures=True)


class PageCommands:
    """One page's commands (``commander``: it has logged in; else it watches, and may
    stop), their replies through its ``page`` sender."""

    def __init__(self, daemon: Daemon, page: PageSender, commander: bool) -> None:
        self.daemon = daemon
        self.page = page
        self.commander = commander
        self.in_flight = 0          # commands at the daemon (a stop aside)
        self.unanswered = 0         # and stops waiting for theirs

    async def room(self) -> None:
        """Until the page has fewer than :data:`MAX_OUTSTANDING` commands unanswered or
        replies unsent (or its sender has ended)."""
        while (self.unanswered + self.page.unsent >= MAX_OUTSTANDING
               and not self.page.ended):
            await self.page.progress()

    def take(self, message: WSMessage) -> None:
        """A message the page sent: refused at once, or on its way to the daemon."""
        try:
            request = parse_request(message)
        except RequestError as err:
            self.page.reply({"kind": "reply", "id": None, "command": None, "ok": False,
                             "error": f"refused: {err}"})
            return
        name, ident = request.get("command"), request.get("id")
        out = {"kind": "reply", "id": ident, "command": name}
        if name == "stop":
            self._wait(self.daemon.stops.request(), out)
        elif name == "images":          # the page's own stream, watching or not
            self.page.reply({**out, **self.daemon.image_rate(self.page, request)})
        elif not self.commander:
            self.page.reply({**out, "ok": False, "error": f"{str(name)[:40]}: refused, this "
                             "page only watches (and may stop): it has not logged in; open "
                             "the address with ?token= that headd web printed at start"})
        elif self.in_flight >= MAX_IN_FLIGHT:
            self.page.reply({**out, "ok": False, "error": f"{str(name)[:40]}: refused, this "
                             f"page has {MAX_IN_FLIGHT} commands in flight (at most "
                             f"{MAX_IN_FLIGHT}); wait for a reply"})
        else:
            self.in_flight += 1
            loop = asyncio.get_running_loop()
            future = loop.run_in_executor(self.daemon.workers, self.daemon.command, request)
            future.add_done_callback(self._command_done)
            self._wait(future, {})

    def _command_done(self, _: Any) -> None:
        self.in_flight -= 1

    def _wait(self, future: asyncio.Future[dict[str, Any]], out: dict[str, Any]) -> None:
        self.unanswered += 1

        def answered(done: asyncio.Future[dict[str, Any]]) -> None:
            self.unanswered -= 1
            if done.cancelled():
                return
            error = done.exception()
            self.page.reply({**out, **(done.result() if error is None
                                       else {"ok": False, "error": str(error)})})
        future.add_done_callback(answered)
