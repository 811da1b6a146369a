"""Who may use the page (docs/daemon.md, "The live page"; docs/design.md).

Every request must name one of the server's own hosts in its ``Host`` header: a page of
another site that has made its own name resolve to this machine (DNS rebinding) names
that, and is refused (403) on every route. A websocket must also come from this server's
own page (its ``Origin`` is exactly ``http://`` and the ``Host``, port included). And a
page commands only once it has logged in: the token ``headd web`` prints at start (or
the operator's, from a file) given once as ``/?token=...`` is exchanged for a session
cookie (HttpOnly, SameSite=Strict); a page without it watches, and may stop.
"""

from __future__ import annotations

import hmac
import ipaddress
import logging
import re
import secrets
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from urllib.parse import urlsplit

from aiohttp import web
from aiohttp.abc import AbstractAccessLogger

SESSION_COOKIE = "headd_session"
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")


def serves_loopback(bind: str) -> bool:
    """Whether a server bound to ``bind`` is reached on this machine's loopback too."""
    if bind in ("", "0.0.0.0", "::", "localhost"):
        return True
    try:
        return ipaddress.ip_address(bind).is_loopback
    except ValueError:
        return False


def own_hosts(bind: str, allowed: tuple[str, ...] = ()) -> frozenset[str]:
    """The host names a request may give: the bound address, the loopback names when
    loopback reaches the server, and the names the operator lists (``--allow-host``)."""
    names = {bind.lower().strip("[]"), *(a.lower() for a in allowed)}
    if serves_loopback(bind):
        names.update(LOOPBACK_NAMES)
    return frozenset(n for n in names if n not in ("", "0.0.0.0", "::"))


def host_name_error(name: str) -> str | None:
    """Why ``name`` cannot be given to ``--allow-host`` (None: it can)."""
    try:
        ipaddress.ip_address(name)
        return None
    except ValueError:
        pass
    if re.fullmatch(r"[A-Za-z0-9]([A-Za-z0-9.-]{0,251}[A-Za-z0-9])?", name):
        return None
    return f"{name[:80]!r} is not a host name or address (give it without a port)"


@dataclass
class Access:
    """The server's own ``hosts`` and ``port``, and its login ``token``; ``session`` is
    the cookie a logged-in page holds (one for all of them, new at each start)."""

    hosts: frozenset[str]
    port: int
    token: str
    session: str = field(default_factory=lambda: secrets.token_urlsafe(32))

    def host_allowed(self, host: str | None) -> bool:
        """Whether a ``Host`` header names this server (its name, and its port if any)."""
        if not host:
            return False
        parts = urlsplit(f"//{host}")
        if parts.netloc != host or "@" in host:    # a path, a query or a user: not a host
            return False
        try:
            port = parts.port
        except ValueError:
            return False
        return (parts.hostname or "") in self.hosts and (port or 80) == self.port

    def gives_token(self, request: web.Request) -> bool:
        """Whether ``request`` gives the token itself (``?token=``)."""
        token = request.query.get("token", "")
        return bool(token) and hmac.compare_digest(token.encode(), self.token.encode())

    def logged_in(self, request: web.Request) -> bool:
        """Whether ``request`` carries the session cookie, or the token itself
        (``?token=``: a tool's websocket)."""
        cookie = request.cookies.get(SESSION_COOKIE, "")
        return (hmac.compare_digest(cookie.encode(), self.session.encode())
                or self.gives_token(request))

    def log_in(self, response: web.StreamResponse) -> None:
        response.set_cookie(SESSION_COOKIE, self.session, httponly=True, samesite="Strict",
                            path="/")


class AccessLog(AbstractAccessLogger):
    """aiohttp's access log (``headd -v web``) without a request's query: the token
    given as ``?token=`` is not written to the log, nor to a journal that keeps it."""

    @property
    def enabled(self) -> bool:
        return self.logger.isEnabledFor(logging.INFO)

    def log(self, request: web.BaseRequest, response: web.StreamResponse,
            time: float) -> None:
        self.logger.info('%s "%s %s" %d %.3f s', request.remote, request.method,
                         request.path, response.status, time)


def same_origin(request: web.Request) -> bool:
    """Whether the request comes from this server's own page (or from no page at all:
    a tool that sends no Origin): its Origin is exactly ``http://`` and the ``Host``; the
    port counts (another server on this host is another origin), the scheme too."""
    origin = request.headers.get("Origin")
    return origin is None or origin == f"http://{request.host}"


def refusal(kind: type[web.HTTPException], text: str) -> web.HTTPException:
    """A refusal that closes its connection (not kept alive: a refused party holds no
    connection of the server's)."""
    response = kind(text=text)
    response.force_close()
    return response


def guard(access: Access) -> Callable[[web.Request, web.Handler],
                                      Awaitable[web.StreamResponse]]:
    """A middleware refusing (403) a request whose ``Host`` is not the server's own, on
    every route, and answering ``/?token=`` with the session cookie (the right token)
    or 403 (a wrong one)."""
    @web.middleware
    async def check(request: web.Request, handler: web.Handler) -> web.StreamResponse:
        if not access.host_allowed(request.headers.get("Host")):
            raise refusal(web.HTTPForbidden, f"this server does not answer to the host "
                          f"{request.headers.get('Host', '')[:80]!r}; it is "
                          f"{', '.join(sorted(access.hosts))} (headd web --allow-host NAME "
                          "adds a name)\n")
        if request.path == "/" and "token" in request.query:
            if not access.gives_token(request):    # the token, whatever cookie comes
                raise refusal(web.HTTPForbidden, "the token is not this server's: open "
                              "the address headd web printed at start\n")
            response = web.HTTPSeeOther("/")       # the token out of the address bar
            access.log_in(response)
            raise response
        return await handler(request)
    return check
