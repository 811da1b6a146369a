"""The page's server (aiohttp): ``/`` the page, ``/page.js`` its script, ``/ws`` its
websocket; and the bridge to the daemon's bus through a :class:`~headd.bus.Client`.

The bridge subscribes to the state, the vergence cycles and the depth map, and to both
cameras' live images while a page wants images (each page its own rate, up to the
camera's; their dense disparity made by :mod:`~headd.web.disparity`); asks for
``status`` once a second (the mode, the soft limits, whether the daemon answers) and for
the depth map as it is when a page opens; and notices the daemon's liveliness token
going; all of it goes to the :class:`Hub`. A
page's commands (home, stop, explore, a jog as a relative ``move``, a click on the right
image) become the daemon's commands (:mod:`~headd.web.commands`: a stop on a line of its
own, the others each on a worker thread, a few of a page's at a time), the reply sent
back to that page. Who may use the page is :mod:`~headd.web.access`'s: a request that
names another host is refused, a websocket of another origin too, and a page that has
not logged in watches (and may stop).

The server's bounds (issue 28): at most :data:`MAX_CONNECTIONS` TCP connections (the
next is closed at once), each given :data:`HEADER_TIMEOUT_S` for its request's headers
and as long idle between requests; at most :data:`MAX_WATCHERS` pages that watch and
:data:`MAX_COMMANDERS` logged in (the next is refused, 503); each page is sent only the
newest image of a camera (none queued) and its bounded replies. The server's memory is
then bounded by these counts, whatever the pages send or do not read.
"""

from __future__ import annotations

import asyncio
import logging
import math
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from importlib import resources
from typing import Any

from aiohttp import WSCloseCode, web

from headd.bus import BusError, Client
from headd.bus.client import undeclare_all
from headd.bus.messages import CommandError
from headd.web.access import Access, AccessLog, guard, refusal, same_origin
from headd.web.commands import MAX_IN_FLIGHT, PageCommands, RequestError, StopLine
from headd.web.disparity import RATE_HZ as DISPARITY_HZ
from headd.web.disparity import DisparityImages
from headd.web.geometry import ImageGeometry, PixelError
from headd.web.hub import Hub, PageSender

log = logging.getLogger(__name__)

STATUS_PERIOD_S = 1.0
MAX_COMMAND_BYTES = 4096
MAX_CONNECTIONS = 4096           # TCP connections at once (about 12 KB each held)
HEADER_TIMEOUT_S = 5.0           # for a request's headers, and a connection's idle time
MAX_WATCHERS = 32                # pages open without the login
MAX_COMMANDERS = 8               # pages open with it
STATIC = {"/": ("index.html", "text/html"), "/page.js": ("page.js", "text/javascript")}
# The page runs only its own script (no inline one, nothing injected), reaches only its
# server, is framed by no other page (which could make a click press its buttons), and
# tells no other site its address.
PAGE_HEADERS = {"Cache-Control": "no-store", "X-Frame-Options": "DENY",
                "Referrer-Policy": "no-referrer",
                "Content-Security-Policy": "default-src 'self'; img-src 'self' blob: data:; "
                "style-src 'self' 'unsafe-inline'; frame-ancestors 'none'"}
# The page's commands: the daemon's command, and how long its reply may take [s].
COMMANDS: dict[str, tuple[str, float]] = {"home": ("home", 90.0), "stop": ("stop", 10.0),
                                          "explore": ("explore", 10.0),
                                          "move": ("move", 60.0),
                                          "fixate_pixel": ("fixate", 90.0)}


@dataclass(frozen=True)
class WebSettings:
    """What each page is sent at most: ``image_hz`` images a second per camera (a page
    asks for its own rate up to it; the daemon's live images come at the camera's),
    ``update_hz`` of each other kind."""

    image_hz: float = 30.0
    update_hz: float = 10.0


class Bridge:
    """The daemon's samples into ``hub``, and the page's commands to the daemon. The
    cameras' live images (``@live/camera/<side>``, at the frame rate) are subscribed to
    only while a page wants images: the daemon encodes none for a server nobody
    watches."""

    def __init__(self, client: Client, hub: Hub, geometry: ImageGeometry,
                 max_image_hz: float = WebSettings.image_hz) -> None:
        self.client = client
        self.hub = hub
        self.geometry = geometry
        self.max_image_hz = max_image_hz
        self._subscribers: list[Any] = []
        self._images: list[Any] = []            # the live images' subscribers, while wanted
        self._map_asked = False                 # a map query on its way
        self.disparity = DisparityImages(hub.put, lambda: self._images != [] and any(
            page.rate("disparity") > 0 for page in list(hub.pages)))
        self._stopping = threading.Event()
        self._status: threading.Thread | None = None
        # The commands' threads, not the loop's default pool: a fixate may wait a minute,
        # and a server told to stop must not wait for it (closing the bus ends it). As
        # many as the logged-in pages may have in flight: none waits for another's.
        self.workers = ThreadPoolExecutor(max_workers=MAX_IN_FLIGHT * MAX_COMMANDERS,
                                          thread_name_prefix="headd-web-cmd")
        self.stops = StopLine(self.send_stop)

    def start(self) -> None:
        client, hub = self.client, self.hub
        self.disparity.start()
        for key, kind in (("state", "state"), ("vergence", "vergence"), ("depth/map", "map")):
            self._subscribers.append(client.subscribe(
                f"{client.prefix}/{key}", lambda _, message, kind=kind: hub.put(kind, message)))
        self._subscribers.append(client.when_gone(
            lambda: hub.put("daemon", {"alive": False, "why": "the daemon went away"})))
        self._status = threading.Thread(target=self._poll_status, name="headd-web-status",
                                        daemon=True)
        self._status.start()

    def _poll_status(self) -> None:
        while not self._stopping.is_set():
            try:
                status = self.client.call("status", timeout_s=2.0)
                self.hub.put("status", status)
                self.hub.put("daemon", {"alive": True, "why": None})
            except (BusError, CommandError) as err:
                self.hub.put("daemon", {"alive": False, "why": str(err)})
            self._stopping.wait(STATUS_PERIOD_S)

    def follow_pages(self) -> None:
        """On the loop: the live images subscribed to while a page wants any, else not."""
        wanted = any(page.rate("left") > 0 for page in self.hub.pages)
        if wanted and not self._images and not self._stopping.is_set():
            hub, disparity = self.hub, self.disparity

            def image(side: str, jpeg: bytes, meta: dict[str, Any]) -> None:
                hub.put(side, (jpeg, meta))
                disparity.offer(side, jpeg, meta)
            self._images = [self.client.subscribe_images(
                side, lambda jpeg, meta, side=side: image(side, jpeg, meta), live=True)
                for side in ("left", "right")]
        elif not wanted and self._images:
            undeclare_all(self._images)

    def image_rate(self, page: PageSender, request: dict[str, Any]) -> dict[str, Any]:
        """On the loop: a page's ``images`` request (``hz``: the images a second per
        camera it wants, 0 for none, "max" for all it may have), granted up to
        :attr:`max_image_hz`."""
        hz = request.get("hz")
        if hz == "max":
            hz = self.max_image_hz
        if not isinstance(hz, (int, float)) or isinstance(hz, bool) or hz < 0:
            return {"ok": False, "error": f"images: hz must be a number of images a second, "
                    f"0 to {self.max_image_hz:g}, or \"max\", not {str(hz)[:40]}"}
        granted = min(float(hz), self.max_image_hz)
        for side in ("left", "right"):
            page.set_rate(side, granted)
        page.set_rate("disparity", min(granted, DISPARITY_HZ))
        self.follow_pages()
        return {"ok": True, "reply": {"image_hz": granted, "max_hz": self.max_image_hz}}

    def ask_map(self) -> None:
        """On the loop: the daemon's depth map as it is now (``cmd/map``), into the hub,
        for a page that opens (what was measured before this server or the page came);
        one query at a time."""
        if self._map_asked:
            return
        self._map_asked = True

        def ask() -> None:
            try:
                self.hub.put("map", self.client.call("map", timeout_s=2.0)["map"])
            except (BusError, CommandError, KeyError) as err:
                log.info("the daemon's depth map could not be had: %s", err)
            finally:
                self._map_asked = False
        self.workers.submit(ask)

    def stop(self) -> None:
        self._stopping.set()
        undeclare_all(self._images)
        undeclare_all(self._subscribers)
        self.disparity.stop()
        if self._status is not None:
            self._status.join(timeout=3.0)
        self.workers.shutdown(wait=False, cancel_futures=True)
        self.stops.close()

    def gone(self) -> str | None:
        """Why the daemon is known not to answer now (None: it answers, or is not known
        not to)."""
        daemon = self.hub.latest.get("daemon")
        return None if daemon is None or daemon["alive"] else daemon["why"] or "gone"

    def send_stop(self) -> dict[str, Any]:
        """On the stop line's thread: the daemon's stop, as the page's outcome."""
        return self._call("stop", None, COMMANDS["stop"][1])

    def _call(self, command: str, payload: dict[str, Any] | None, timeout_s: float
              ) -> dict[str, Any]:
        """The daemon's reply to ``command``, as the page's outcome; an error that says
        what happened (nothing answered, and after how long)."""
        t0 = time.monotonic()
        try:
            return {"ok": True, "reply": self.client.call(command, payload,
                                                          timeout_s=timeout_s)}
        except CommandError as err:
            return {"ok": False, "error": str(err)}
        except BusError:
            waited = time.monotonic() - t0
            why = self.gone()
            return {"ok": False, "error": f"{command}: no daemon answered within "
                    f"{waited:.1f} s" + (f" ({why})" if why else "")
                    + ("; its result is not known" if command != "stop" else "")}

    def command(self, request: dict[str, Any]) -> dict[str, Any]:
        """On a worker thread: the page's ``request`` run as the daemon's command; the
        reply for the page (``ok``, and the daemon's reply or the error)."""
        name = request.get("command")
        out: dict[str, Any] = {"kind": "reply", "id": request.get("id"), "command": name}
        try:
            command, timeout_s = COMMANDS[name]
        except (KeyError, TypeError):
            return {**out, "ok": False, "error": f"unknown command {str(name)[:40]!r}; "
                    f"the page's commands are {', '.join(COMMANDS)}"}
        try:
            payload = self._payload(name, request, out)
        except (PixelError, RequestError) as err:
            return {**out, "ok": False, "error": f"{name}: {err}"}
        why = self.gone()
        if why is not None:
            return {**out, "ok": False, "error": f"{name}: not sent, the daemon is not "
                    f"answering ({why})"}
        return {**out, **self._call(command, payload, timeout_s)}

    def _payload(self, name: str, request: dict[str, Any], out: dict[str, Any]
                 ) -> dict[str, Any] | None:
        """The daemon's payload for the page's command (the daemon checks it again);
        a click's direction is put into ``out`` too."""
        if name == "move":
            axes = request.get("axes")
            if not (isinstance(axes, dict) and axes and all(
                    isinstance(k, str) and isinstance(v, (int, float))
                    and not isinstance(v, bool) for k, v in axes.items())):
                raise RequestError("a jog needs axes, an object of axis names and degrees "
                                   "(a move to as well)")
            return _move(axes, request)
        if name != "fixate_pixel":
            return None
        u, v, sequence = (request.get(k) for k in ("u", "v", "sequence"))
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                   and math.isfinite(x) for x in (u, v, sequence)):
            raise PixelError("a click needs the pixel u, v and the image's sequence, numbers")
        metadata = self.hub.right_image(int(sequence))
        if metadata is None:
            raise PixelError(f"the right image {sequence} is no longer known (clicked on an "
                             "old image?): click again")
        az, el = self.geometry.direction(float(u), float(v), metadata["joints_deg"])
        out["direction"] = {"azimuth_deg": az, "elevation_deg": el, "u": u, "v": v,
                            "sequence": sequence}
        return {"azimuth_deg": round(az, 6), "elevation_deg": round(el, 6)}


def _move(axes: dict[str, float], request: dict[str, Any]) -> dict[str, Any]:
    """The daemon's move of a page's jog (``relative``, the default) or move-to
    (``relative`` false, a ``speed`` given or not)."""
    relative, speed = request.get("relative", True), request.get("speed")
    if not isinstance(relative, bool):
        raise RequestError(f"relative must be true or false, not {str(relative)[:40]}")
    payload: dict[str, Any] = {"axes": axes, "relative": relative}
    if speed is not None:
        if not isinstance(speed, (int, float)) or isinstance(speed, bool) or speed <= 0:
            raise RequestError(f"speed must be a number above 0 (× each axis's configured "
                               f"speed), not {str(speed)[:40]}")
        payload["speed"] = speed
    return payload


class Pages:
    """The pages open, by whether they have logged in, within their bounds; and their
    sockets, which the server's shutdown closes (aiohttp waits for an open websocket's
    handler up to its shutdown timeout, 60 s: a SIGTERM with a page open took that)."""

    def __init__(self) -> None:
        self.open = {True: 0, False: 0}
        self.sockets: set[web.WebSocketResponse] = set()

    async def close_all(self, _app: web.Application) -> None:
        """Each open page told the server is going away (its socket closed)."""
        await asyncio.gather(*(socket.close(code=WSCloseCode.GOING_AWAY,
                                            message=b"headd web is shutting down")
                               for socket in list(self.sockets)))

    def room(self, commander: bool) -> bool:
        return self.open[commander] < (MAX_COMMANDERS if commander else MAX_WATCHERS)


def make_app(bridge: Bridge, access: Access,
             settings: WebSettings = WebSettings()) -> web.Application:
    """The page, its script and its websocket, for ``bridge``'s hub, guarded by
    ``access``."""
    files = {path: (resources.files("headd.web").joinpath("static", name).read_bytes(), kind)
             for path, (name, kind) in STATIC.items()}
    pages = Pages()

    async def static(request: web.Request) -> web.Response:
        body, kind = files[request.path]
        return web.Response(body=body, content_type=kind, headers=PAGE_HEADERS)

    async def websocket(request: web.Request) -> web.StreamResponse:
        if not same_origin(request):
            raise refusal(web.HTTPForbidden, "a page of another origin may not use this head")
        commander = access.logged_in(request)
        if not pages.room(commander):
            raise refusal(web.HTTPServiceUnavailable, f"{pages.open[commander]} pages are "
                          f"open {'logged in' if commander else 'watching'}, the most this "
                          "server takes")
        socket = web.WebSocketResponse(max_msg_size=MAX_COMMAND_BYTES, heartbeat=20.0)
        pages.open[commander] += 1          # before the handshake's wait: counted at once
        try:
            await socket.prepare(request)
            pages.sockets.add(socket)
            await _page(bridge, socket, commander, settings)
        finally:
            pages.sockets.discard(socket)
            pages.open[commander] -= 1
        return socket

    app = web.Application(middlewares=[guard(access)])
    app.on_shutdown.append(pages.close_all)
    for path in STATIC:
        app.router.add_get(path, static)
    app.router.add_get("/ws", websocket)
    return app


async def _page(bridge: Bridge, socket: web.WebSocketResponse, commander: bool,
                settings: WebSettings) -> None:
    """One page, until its socket closes: what it is sent, and its commands."""
    rates = {"left": settings.image_hz, "right": settings.image_hz,
             "disparity": DISPARITY_HZ}
    page = PageSender(bridge.hub, socket, rates, settings.update_hz)
    page.reply({"kind": "login", "commander": commander})
    bridge.hub.pages.add(page)
    bridge.follow_pages()
    bridge.ask_map()
    sender = asyncio.create_task(page.run())
    commands = PageCommands(bridge, page, commander)
    try:
        while not socket.closed:
            await commands.room()           # not read while its replies wait
            message = await socket.receive()
            if message.type in (web.WSMsgType.CLOSE, web.WSMsgType.CLOSING,
                                web.WSMsgType.CLOSED, web.WSMsgType.ERROR):
                break
            commands.take(message)
    finally:
        bridge.hub.pages.discard(page)
        bridge.follow_pages()
        sender.cancel()


class _Refused(asyncio.Protocol):
    """A connection beyond :data:`MAX_CONNECTIONS`: closed at once."""

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        transport.close()


def url_of(host: str, port: int) -> str:
    """The page's address (an IPv6 address in brackets)."""
    return f"http://[{host}]:{port}/" if ":" in host else f"http://{host}:{port}/"


async def serve(client: Client, geometry: ImageGeometry, bind: str, port: int,
                settings: WebSettings = WebSettings(), *, token: str,
                allowed_hosts: tuple[str, ...] = (), ready: Any = None) -> None:
    """Serve the page on ``bind``:``port`` until SIGINT or SIGTERM, to the host names
    :func:`~headd.web.access.own_hosts` gives, the login ``token``; ``ready(url, port)``
    once it listens (the port it has: ``port`` 0 takes a free one). An address that
    cannot be had is an OSError (the caller says so)."""
    import signal

    from headd.web.access import own_hosts

    loop = asyncio.get_running_loop()
    hub = Hub(loop)
    bridge = Bridge(client, hub, geometry, settings.image_hz)
    access = Access(own_hosts(bind, allowed_hosts), port, token)
    runner = web.AppRunner(make_app(bridge, access, settings), handle_signals=False,
                           keepalive_timeout=HEADER_TIMEOUT_S, access_log_class=AccessLog)
    await runner.setup()
    server = runner.server
    assert server is not None

    def connection() -> asyncio.Protocol:
        return server() if len(server.connections) < MAX_CONNECTIONS else _Refused()

    listening = None
    try:
        listening = await loop.create_server(connection, bind or None, port)
        access.port = listening.sockets[0].getsockname()[1]
        bridge.start()
        if ready is not None:
            ready(url_of(bind or "127.0.0.1", access.port), access.port)
        stop = asyncio.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        await stop.wait()
    finally:
        if listening is not None:
            listening.close()
        bridge.stop()
        await runner.cleanup()
