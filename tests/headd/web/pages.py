"""A page as a test drives it: an aiohttp websocket to ``headd web``, logged in (the
token given once, the session cookie kept) or not, that sends commands and waits for
their replies."""

from __future__ import annotations

import json
from typing import Any

import aiohttp


class Page:
    """One page's websocket; ``login``: first log in with the token as a browser would."""

    def __init__(self, url: str, token: str | None = None, *,
                 headers: dict[str, str] | None = None) -> None:
        self.url, self.token, self.headers = url, token, headers or {}
        self.ids = 0

    async def __aenter__(self) -> Page:
        # unsafe: keep cookies of an IP address (127.0.0.1), as a browser does
        self.session = aiohttp.ClientSession(cookie_jar=aiohttp.CookieJar(unsafe=True))
        try:
            if self.token is not None:
                async with self.session.get(f"{self.url}?token={self.token}",
                                            allow_redirects=False) as reply:
                    assert reply.status == 303, reply.status
            self.ws = await self.session.ws_connect(f"{self.url.replace('http', 'ws')}ws",
                                                    headers=self.headers)
        except BaseException:
            await self.session.close()
            raise
        return self

    async def __aexit__(self, *_: Any) -> None:
        await self.ws.close()
        await self.session.close()

    async def send(self, request: dict[str, Any]) -> Any:
        self.ids += 1
        request = {**request, "id": request.get("id", self.ids)}
        await self.ws.send_str(json.dumps(request))
        return request["id"]

    async def json(self, timeout_s: float = 30.0) -> dict[str, Any]:
        """The next JSON message (images skipped)."""
        while True:
            message = await self.ws.receive(timeout=timeout_s)
            if message.type == aiohttp.WSMsgType.TEXT:
                return json.loads(message.data)
            assert message.type == aiohttp.WSMsgType.BINARY, message

    async def reply(self, ident: Any = None, timeout_s: float = 30.0) -> dict[str, Any]:
        """The next reply (to ``ident``, if given)."""
        while True:
            message = await self.json(timeout_s)
            if message["kind"] == "reply" and (ident is None or message["id"] == ident):
                return message

    async def call(self, request: dict[str, Any], timeout_s: float = 30.0) -> dict[str, Any]:
        return await self.reply(await self.send(request), timeout_s)
