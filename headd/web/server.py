"""The page's server (aiohttp): ``/`` the page, ``/page.js`` its script, ``/ws`` its
websocket; and the bridge to the daemon's bus through a :class:`~headd.bus.Client`.

The bridge subscribes to both cameras, the state, the vergence cycles and the depth map,
asks for ``status`` once a second (the mode, the soft limits, whether the daemon answers)
and notices the daemon's liveliness token going; all of it goes to the :class:`Hub`. A
page's commands (home, stop, explore, a jog as a relative ``move``, a click on the right
image) become the daemon's commands, each on a worker thread (a ``fixate`` waits for
its convergence), the reply sent back to that page. A websocket whose ``Origin`` is not
this server's is refused: another site open in the same browser must not command the
head.
"""

from __future__ import annotations

import asyncio
import logging
import math
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from importlib import resources
from typing import Any
from urllib.parse import urlsplit

from aiohttp import WSMsgType, web

from headd.bus import BusError, Client
from headd.bus.client import undeclare_all
from headd.bus.messages import CommandError
from headd.web.geometry import ImageGeometry, PixelError
from headd.web.hub import Hub, PageSender

log = logging.getLogger(__name__)

STATUS_PERIOD_S = 1.0
MAX_COMMAND_BYTES = 4096
STATIC = {"/": ("index.html", "text/html"), "/page.js": ("page.js", "text/javascript")}
# The page's commands: the daemon's command, and how long its reply may take [s].
COMMANDS: dict[str, tuple[str, float]] = {"home": ("home", 90.0), "stop": ("stop", 10.0),
                                          "explore": ("explore", 10.0),
                                          "move": ("move", 60.0),
                                          "fixate_pixel": ("fixate", 90.0)}


@dataclass(frozen=True)
class WebSettings:
    """What each page is sent at most: ``image_hz`` images a second per camera,
    ``update_hz`` of each other kind."""

    image_hz: float = 10.0
    update_hz: float = 10.0


class Bridge:
    """The daemon's samples into ``hub``, and the page's commands to the daemon."""

    def __init__(self, client: Client, hub: Hub, geometry: ImageGeometry) -> None:
        self.client = client
        self.hub = hub
        self.geometry = geometry
        self._subscribers: list[Any] = []
        self._stopping = threading.Event()
        self._status: threading.Thread | None = None
        # The commands' threads, not the loop's default pool: a fixate may wait a minute,
        # and a server told to stop must not wait for it (closing the bus ends it).
        self.workers = ThreadPoolExecutor(max_workers=4, thread_name_prefix="headd-web-cmd")

    def start(self) -> None:
        client, hub = self.client, self.hub
        for side in ("left", "right"):
            self._subscribers.append(client.subscribe_images(
                side, lambda jpeg, meta, side=side: hub.put(side, (jpeg, meta))))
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

    def stop(self) -> None:
        self._stopping.set()
        undeclare_all(self._subscribers)
        if self._status is not None:
            self._status.join(timeout=3.0)
        self.workers.shutdown(wait=False, cancel_futures=True)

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
            return {**out, "ok": True,
                    "reply": self.client.call(command, payload, timeout_s=timeout_s)}
        except (BusError, CommandError, PixelError) as err:
            return {**out, "ok": False, "error": str(err)}

    def _payload(self, name: str, request: dict[str, Any], out: dict[str, Any]
                 ) -> dict[str, Any] | None:
        """The daemon's payload for the page's command (the daemon checks it again);
        a click's direction is put into ``out`` too."""
        if name == "move":
            return {"axes": request.get("axes"), "relative": True}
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


def same_origin(request: web.Request) -> bool:
    """Whether the request comes from this server's own page (or from no page at all:
    a tool that sends no Origin)."""
    origin = request.headers.get("Origin")
    return origin is None or urlsplit(origin).netloc == request.host


def make_app(bridge: Bridge, settings: WebSettings = WebSettings()) -> web.Application:
    """The page, its script and its websocket, for ``bridge``'s hub."""
    files = {path: (resources.files("headd.web").joinpath("static", name).read_bytes(), kind)
             for path, (name, kind) in STATIC.items()}

    async def static(request: web.Request) -> web.Response:
        body, kind = files[request.path]
        return web.Response(body=body, content_type=kind,
                            headers={"Cache-Control": "no-store"})

    async def websocket(request: web.Request) -> web.StreamResponse:
        if not same_origin(request):
            raise web.HTTPForbidden(text="a page of another origin may not use this head")
        socket = web.WebSocketResponse(max_msg_size=MAX_COMMAND_BYTES, heartbeat=20.0)
        await socket.prepare(request)
        rates = {"left": settings.image_hz, "right": settings.image_hz}
        page = PageSender(bridge.hub, socket, rates, settings.update_hz)
        bridge.hub.pages.add(page)
        sender = asyncio.create_task(page.run())
        try:
            async for message in socket:
                if message.type != WSMsgType.TEXT:
                    continue
                try:
                    request_json = message.json()
                except ValueError:
                    continue
                if isinstance(request_json, dict):
                    task = asyncio.create_task(_answer(bridge, page, request_json))
                    answering.add(task)            # held until done: a task is weakly kept
                    task.add_done_callback(answering.discard)
        finally:
            bridge.hub.pages.discard(page)
            sender.cancel()
        return socket

    answering: set[asyncio.Task] = set()
    app = web.Application()
    for path in STATIC:
        app.router.add_get(path, static)
    app.router.add_get("/ws", websocket)
    return app


async def _answer(bridge: Bridge, page: PageSender, request: dict[str, Any]) -> None:
    loop = asyncio.get_running_loop()
    page.reply(await loop.run_in_executor(bridge.workers, bridge.command, request))


async def serve(client: Client, geometry: ImageGeometry, bind: str, port: int,
                settings: WebSettings = WebSettings(), *,
                ready: Any = None) -> None:
    """Serve the page on ``bind``:``port`` until SIGINT or SIGTERM; ``ready(url)`` once
    it listens. An address that cannot be had is an OSError (the caller says so)."""
    import signal

    loop = asyncio.get_running_loop()
    hub = Hub(loop)
    bridge = Bridge(client, hub, geometry)
    runner = web.AppRunner(make_app(bridge, settings), handle_signals=False)
    await runner.setup()
    try:
        await web.TCPSite(runner, bind, port).start()
        bridge.start()
        if ready is not None:
            ready(f"http://{bind}:{port}/")
        stop = asyncio.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        await stop.wait()
    finally:
        bridge.stop()
        await runner.cleanup()
