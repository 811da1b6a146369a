"""The newest of each thing the page shows, and each open page's sender.

Zenoh's threads hand each sample to the hub (:meth:`Hub.put`, which never blocks: it
schedules the change on the event loop); the hub keeps only the newest of each kind
(the left image, the right image, the state, the vergence cycle, the depth map, the
status) and tells every page. Each page's :class:`PageSender` sends the newest of what
changed, each kind at most at its rate: a slow browser (its socket's buffer full, so
the send waits) gets fewer updates, never a queue, and never holds up the bus or the
other pages. A reply to a command is never dropped: it goes before what changed. Each
JSON message says how old its sample was when sent (``age_s``, an image's in its
metadata): the page shows what it no longer knows as unknown, also just after it opened.
"""

from __future__ import annotations

import asyncio
import json
import math
import struct
from collections import OrderedDict, deque
from typing import Any, Protocol

# The first byte of an image's binary message: a camera's, or the disparity of a pair.
IMAGE_KINDS = {"left": 0, "right": 1, "disparity": 2}
KEEP_RIGHT = 64                            # right images' metadata kept for clicks
STAMPED = {"map"}      # kinds that come by query and publication: the newer ``t`` wins


def _stamp(message: Any) -> float:
    return message.get("t", 0.0) if isinstance(message, dict) else -1.0


class Socket(Protocol):
    """What a sender needs of a websocket (aiohttp's ``WebSocketResponse``)."""

    closed: bool

    async def send_str(self, data: str) -> None: ...
    async def send_bytes(self, data: bytes) -> None: ...


def _period(hz: float) -> float:
    return math.inf if hz <= 0 else 1.0 / hz


def image_message(side: str, jpeg: bytes, metadata: dict[str, Any]) -> bytes:
    """An image for the page: its side (one byte), its metadata's length (4 bytes, big
    endian), the metadata as JSON, then the JPEG."""
    meta = json.dumps(metadata, separators=(",", ":")).encode()
    return struct.pack(">BI", IMAGE_KINDS[side], len(meta)) + meta + jpeg


class Hub:
    """The newest samples, by kind; the pages open; the right images' metadata by
    sequence (what a click on the right image is reckoned from)."""

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self.loop = loop
        self.latest: dict[str, Any] = {}
        self.arrived: dict[str, float] = {}          # loop time of each kind's newest
        self.pages: set[PageSender] = set()
        self._right: OrderedDict[int, dict[str, Any]] = OrderedDict()

    def put(self, kind: str, value: Any) -> None:
        """From any thread: ``value`` is now the newest ``kind``."""
        try:
            self.loop.call_soon_threadsafe(self._set, kind, value)
        except RuntimeError:               # the loop has closed: the server is going
            pass

    def _set(self, kind: str, value: Any) -> None:
        if kind in STAMPED and _stamp(value) < _stamp(self.latest.get(kind)):
            return          # the map a query got, older than one published meanwhile
        self.latest[kind] = value
        self.arrived[kind] = self.loop.time()
        if kind == "right":
            metadata = value[1]
            self._right[metadata["sequence"]] = metadata
            while len(self._right) > KEEP_RIGHT:
                self._right.popitem(last=False)
        for page in self.pages:
            page.changed(kind)

    def right_image(self, sequence: int) -> dict[str, Any] | None:
        """The metadata of the right image of pair ``sequence``, if it came lately."""
        return self._right.get(sequence)


class PageSender:
    """One page's updates: the newest of each kind that changed, each kind at most
    ``rates_hz[kind]`` times a second (others: ``default_hz``), and the replies to its
    commands in order."""

    def __init__(self, hub: Hub, socket: Socket, rates_hz: dict[str, float],
                 default_hz: float = 10.0) -> None:
        self.hub = hub
        self.socket = socket
        self._periods = {kind: _period(hz) for kind, hz in rates_hz.items()}
        self._default_s = 1.0 / default_hz
        self._pending: set[str] = set(hub.latest)      # what there is, at once
        self._replies: deque[dict[str, Any]] = deque()
        self._next: dict[str, float] = {}
        self._wake = asyncio.Event()
        self._wake.set()
        self.sent = {kind: 0 for kind in IMAGE_KINDS}   # images sent, by side
        self._progress = asyncio.Event()    # a reply sent, or the sender ended
        self.ended = False

    def changed(self, kind: str) -> None:
        self._pending.add(kind)
        self._wake.set()

    def set_rate(self, kind: str, hz: float) -> None:
        """``kind`` at most ``hz`` times a second from now on (0: none)."""
        self._periods[kind] = _period(hz)
        self._next.pop(kind, None)
        self._wake.set()

    def rate(self, kind: str) -> float:
        period = self._periods.get(kind, self._default_s)
        return 0.0 if period == math.inf else 1.0 / period

    def reply(self, message: dict[str, Any]) -> None:
        self._replies.append(message)
        self._wake.set()

    @property
    def unsent(self) -> int:
        """Replies not yet written to the socket."""
        return len(self._replies)

    async def progress(self) -> None:
        """Until a reply has been sent or the sender has ended (or a second has gone)."""
        self._progress.clear()
        try:
            await asyncio.wait_for(self._progress.wait(), 1.0)
        except TimeoutError:
            pass

    async def run(self) -> None:
        """Until the socket closes (or this task is cancelled)."""
        try:
            await self._run()
        finally:
            self.ended = True
            self._progress.set()

    async def _run(self) -> None:
        loop = self.hub.loop
        while not self.socket.closed:
            await self._wake.wait()
            self._wake.clear()
            while (self._pending or self._replies) and not self.socket.closed:
                while self._replies:
                    await self.socket.send_str(json.dumps(self._replies[0]))
                    self._replies.popleft()
                    self._progress.set()
                now = loop.time()
                ready = [k for k in self._pending if now >= self._next.get(k, 0.0)
                         and self._periods.get(k) != math.inf]
                if not ready:
                    waiting = [self._next[k] for k in self._pending if k in self._next]
                    if not waiting:
                        break       # only kinds the page asked none of: until it asks
                    try:            # a reply, or nothing new, wakes it sooner
                        await asyncio.wait_for(self._wake.wait(), min(waiting) - now)
                        self._wake.clear()
                    except TimeoutError:
                        pass
                    continue
                for kind in ready:
                    self._pending.discard(kind)
                    self._next[kind] = now + self._periods.get(kind, self._default_s)
                    await self._send(kind, self.hub.latest[kind])   # the newest by now

    async def _send(self, kind: str, value: Any) -> None:
        age_s = round(self.hub.loop.time() - self.hub.arrived.get(kind, 0.0), 3)
        if kind in IMAGE_KINDS:
            jpeg, metadata = value
            await self.socket.send_bytes(image_message(kind, jpeg, {**metadata,
                                                                    "age_s": age_s}))
            self.sent[kind] += 1
        else:
            await self.socket.send_str(json.dumps({"kind": kind, "data": value,
                                                   "age_s": age_s}))
