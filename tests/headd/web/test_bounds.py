"""Issue 28, defect 7: ``headd web``'s bounds, against real processes on loopback. A
request whose headers never end is closed after :data:`HEADER_TIMEOUT_S` (it was held
40 s and more); pages beyond :data:`MAX_WATCHERS` that watch are refused (503) while a
logged-in page is still let in and its stop answered. Their memory under 2,000 idle
sockets, 1,000 half-open requests and a command flood is ``headd bench web``'s."""

from __future__ import annotations

import asyncio
import time

import aiohttp

from headd.web.server import HEADER_TIMEOUT_S, MAX_WATCHERS
from tests.headd.web.pages import Page


def test_a_request_whose_headers_never_end_is_closed(served):
    async def half_open(n: int) -> list[float]:
        t0 = time.monotonic()
        opened = [await asyncio.open_connection("127.0.0.1", served.port) for _ in range(n)]
        for _, writer in opened:
            writer.write(f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{served.port}\r\nX-A: ".encode())
            await writer.drain()

        async def closed(reader: asyncio.StreamReader) -> float:
            while await reader.read(1024):     # the server's close: end of file
                pass
            return time.monotonic() - t0
        try:
            return await asyncio.wait_for(asyncio.gather(*(closed(r) for r, _ in opened)),
                                          HEADER_TIMEOUT_S + 20)
        finally:
            for _, writer in opened:
                writer.close()
    seconds = asyncio.run(half_open(50))
    print(f"half-open requests closed after {min(seconds):.1f}-{max(seconds):.1f} s")
    assert max(seconds) < HEADER_TIMEOUT_S + 20 and min(seconds) >= HEADER_TIMEOUT_S - 1


def test_pages_beyond_the_bound_are_refused_and_a_logged_in_one_still_stops(served):
    async def many() -> tuple[int, list[int], dict]:
        async with aiohttp.ClientSession() as session:
            url = f"{served.url.replace('http', 'ws')}ws"
            opened, refused = [], []
            try:
                for _ in range(MAX_WATCHERS + 10):
                    try:
                        opened.append(await session.ws_connect(url))
                    except aiohttp.WSServerHandshakeError as err:
                        refused.append(err.status)
                async with Page(served.url, served.token) as page:
                    assert (await page.json())["commander"]
                    reply = await page.call({"command": "stop"}, timeout_s=10)
            finally:
                for ws in opened:
                    await ws.close()
            return len(opened), refused, reply
    opened, refused, reply = asyncio.run(many())
    assert opened == MAX_WATCHERS and refused == [503] * 10
    assert reply["ok"] and reply["reply"]["stopped"]
