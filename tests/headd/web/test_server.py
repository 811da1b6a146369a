"""headd web's server parts without a daemon: each page's sender (the newest of each
kind, at most at its rate; a slow page gets fewer, never a backlog) and the page's
commands refused with the reason before anything reaches the bus."""

from __future__ import annotations

import asyncio
import json

from headd.drivers.model import KIEL
from headd.web.geometry import ImageGeometry
from headd.web.hub import Hub, PageSender
from headd.web.server import Bridge


class Socket:
    """A page's websocket that takes ``delay_s`` to send each message."""

    def __init__(self, delay_s: float = 0.0) -> None:
        self.closed = False
        self.delay_s = delay_s
        self.texts: list[dict] = []

    async def send_str(self, data: str) -> None:
        await asyncio.sleep(self.delay_s)
        self.texts.append(json.loads(data))

    async def send_bytes(self, data: bytes) -> None:
        await asyncio.sleep(self.delay_s)


def run_page(delay_s: float, updates: int, every_s: float) -> list[dict]:
    """``updates`` states put every ``every_s`` into a hub with one page (10 Hz)."""
    async def main() -> list[dict]:
        hub = Hub(asyncio.get_running_loop())
        socket = Socket(delay_s)
        page = PageSender(hub, socket, {}, default_hz=10.0)
        hub.pages.add(page)
        task = asyncio.create_task(page.run())
        for i in range(updates):
            hub.put("state", {"n": i})
            await asyncio.sleep(every_s)
        await asyncio.sleep(0.5)              # what is due goes out
        socket.closed = True
        task.cancel()
        return socket.texts
    return asyncio.run(main())


def test_a_page_gets_the_newest_state_at_most_at_its_rate():
    sent = run_page(0.0, updates=100, every_s=0.01)        # 100 Hz for a second
    numbers = [m["data"]["n"] for m in sent]
    assert 5 <= len(numbers) <= 13                          # about 10 Hz, not 100
    assert numbers == sorted(numbers) and numbers[-1] == 99  # the newest, in the end


def test_a_slow_page_gets_fewer_never_a_backlog():
    sent = run_page(0.3, updates=100, every_s=0.01)        # each send takes 0.3 s
    numbers = [m["data"]["n"] for m in sent]
    assert 2 <= len(numbers) <= 6 and numbers[-1] == 99


def bridge() -> Bridge:
    loop = asyncio.new_event_loop()
    return Bridge(None, Hub(loop), ImageGeometry(KIEL))   # no bus: refused before it


def test_the_pages_commands_are_refused_with_the_reason_before_the_bus():
    b = bridge()
    unknown = b.command({"id": 1, "command": "reboot"})
    assert not unknown["ok"] and "the page's commands are home, stop" in unknown["error"]
    bad = b.command({"id": 2, "command": "fixate_pixel", "u": "x", "v": 1, "sequence": 3})
    assert not bad["ok"] and "needs the pixel u, v" in bad["error"]
    gone = b.command({"id": 3, "command": "fixate_pixel", "u": 10, "v": 10, "sequence": 7})
    assert not gone["ok"] and "no longer known" in gone["error"] and gone["id"] == 3


def test_stops_asked_while_one_is_on_its_way_are_joined_into_the_next():
    """The stop line: 1,000 stops asked while one is on its way put two on the bus (the
    first, and one for all asked after it), and every one is answered by a stop sent
    after it was asked."""
    import threading
    import time

    from headd.web.commands import StopLine

    sent: list[float] = []
    lock = threading.Lock()
    all_asked = threading.Event()

    def send() -> dict:
        with lock:
            sent.append(time.monotonic())
        all_asked.wait(30)                  # the daemon's round trip: until all are asked
        return {"ok": True, "reply": {"n": len(sent)}}

    async def main() -> list[tuple[float, dict]]:
        line = StopLine(send)
        asked = []
        for _ in range(1000):
            asked.append((time.monotonic(), line.request()))
            await asyncio.sleep(0)
        all_asked.set()
        outcomes = [(t, await f) for t, f in asked]
        line.close()
        return outcomes
    outcomes = asyncio.run(main())
    assert len(sent) == 2
    for asked_at, outcome in outcomes:     # by a stop sent after it was asked
        assert outcome["ok"] and sent[outcome["reply"]["n"] - 1] >= asked_at
    assert [o["reply"]["n"] for _, o in outcomes] == [1] + [2] * 999
