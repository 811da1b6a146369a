"""Issue 28, defects 2, 8, 9, 10 and 11: who may use the page of ``headd web`` (against
``headd run`` on the simulator, real processes on loopback, real websockets): a request
naming another host is refused (403) on every route (DNS rebinding), a websocket of
another origin too (another port of this host included), a page without the login
watches and may stop but not command, the page's jog is relative; its inputs each get
one clear reply; ``--port`` out of range is one line, ``--port 0`` and ``--bind ::1``
print the address served."""

from __future__ import annotations

import asyncio
import json
import struct
import subprocess
import sys
import urllib.request

import aiohttp
import pytest

from headd.web.commands import MAX_IN_FLIGHT
from tests.conftest import ROOT
from tests.headd.web.conftest import Served, printed_login, start, stop, until
from tests.headd.web.pages import Page

EVIL = "rebind.evil.example"


@pytest.fixture(scope="module")
def served(own_served: Served) -> Served:
    """This module's own daemon: its long fixate needs a depth map with no point near its
    pixel yet, and its bad-input test reads headd web's whole log."""
    return own_served


def pan(served: Served) -> float:
    client = served.client()
    try:
        return client.call("status")["axes"]["pan"]["position_deg"]
    finally:
        client.close()


def move_pan(served: Served, degrees: float) -> None:
    client = served.client()
    try:
        client.call("move", {"axes": {"pan": degrees}}, timeout_s=60)
    finally:
        client.close()


def get_status(url: str, host: str) -> int:
    request = urllib.request.Request(url, headers={"Host": host})
    try:
        with urllib.request.urlopen(request, timeout=5) as reply:
            return reply.status
    except urllib.error.HTTPError as err:
        return err.code


def test_a_host_not_the_servers_own_is_refused_on_every_route(served):
    port = served.port
    for path in ("", "page.js", "ws", f"?token={served.token}"):
        assert get_status(served.url + path, f"{EVIL}:{port}") == 403, path
    assert get_status(served.url, f"127.0.0.1:{port + 1}") == 403      # another port
    assert get_status(served.url, f"localhost:{port}") == 200
    assert get_status(served.url, f"127.0.0.1:{port}") == 200


def test_a_host_with_a_user_or_a_path_is_refused(served):
    """A ``Host`` is a name and a port: with a user (``x@``), a path or a query in it,
    it names no host of the server's."""
    port = served.port
    for host in (f"x@127.0.0.1:{port}", f"{EVIL}@127.0.0.1:{port}", f"127.0.0.1:{port}/x",
                 f"127.0.0.1:{port}?x"):
        assert get_status(served.url, host) == 403, host


def jog_refused_as(served: Served, token: str | None, headers: dict[str, str]) -> int | None:
    """The status a page's websocket opened with ``headers`` (logged in with ``token``)
    is refused with; None: it was let in, and sent a jog of pan +1 deg."""
    async def jog() -> int | None:
        try:
            async with Page(served.url, token, headers=headers) as page:
                await page.call({"command": "move", "axes": {"pan": 1}})
        except aiohttp.WSServerHandshakeError as err:
            return err.status
        return None
    return asyncio.run(jog())


def test_a_dns_rebinding_page_cannot_move_the_head(served):
    """What a browser sends once the attacker's name resolves to 127.0.0.1: its own
    name as Host and Origin. Refused, and the head has not moved."""
    before = pan(served)
    evil = f"{EVIL}:{served.port}"
    assert jog_refused_as(served, None, {"Host": evil, "Origin": f"http://{evil}"}) == 403
    assert pan(served) == pytest.approx(before, abs=0.01)


def test_another_port_of_this_host_is_another_origin(served):
    """A logged-in browser's page served by another port of 127.0.0.1 (another program's
    page) may not use this head's websocket; the head has not moved."""
    before = pan(served)
    origin = f"http://127.0.0.1:{served.port + 1}"
    assert jog_refused_as(served, served.token, {"Origin": origin}) == 403
    assert pan(served) == pytest.approx(before, abs=0.01)


def test_another_scheme_of_this_host_and_port_is_another_origin(served):
    """The page's own origin is ``http://`` and the Host: an ``https://`` page (or a
    userinfo in the Origin) is another, refused, and the head has not moved."""
    before = pan(served)
    host = f"127.0.0.1:{served.port}"
    for value in (f"https://{host}", f"ws://{host}", f"http://x@{host}"):
        assert jog_refused_as(served, served.token, {"Origin": value}) == 403, value
    assert pan(served) == pytest.approx(before, abs=0.01)


def test_a_wrong_token_is_refused_whatever_cookie_comes_with_it(served):
    """``/?token=`` is answered by the token given, not by the session cookie sent with
    it: a wrong one is 403 from a logged-in browser too."""
    async def wrong_token() -> int:
        async with Page(served.url, served.token) as page:
            async with page.session.get(f"{served.url}?token=x{served.token}",
                                        allow_redirects=False) as reply:
                return reply.status
    assert asyncio.run(wrong_token()) == 403


def test_a_page_without_the_login_watches_and_may_stop_but_not_command(served):
    before = pan(served)

    async def watcher() -> tuple[dict, dict, dict, dict]:
        async with Page(served.url) as page:
            login = await page.json()
            state = await page.json()
            move = await page.call({"command": "move", "axes": {"pan": 2}})
            halt = await page.call({"command": "stop"})
            return login, state, move, halt
    login, state, move, halt = asyncio.run(watcher())
    assert login == {"kind": "login", "commander": False}
    assert state["kind"] in ("state", "status", "daemon", "vergence", "map")   # it watches
    assert not move["ok"] and "only watches" in move["error"] and "token" in move["error"]
    assert halt["ok"] and halt["reply"]["stopped"], halt
    assert pan(served) == pytest.approx(before, abs=0.01)
    # A wrong token is refused, and gives no session.
    assert get_status(f"{served.url}?token=x{served.token}", f"127.0.0.1:{served.port}") == 403


def test_the_pages_jog_is_relative_to_where_the_head_is(served):
    move_pan(served, 40.0)

    async def jog() -> dict:
        async with Page(served.url, served.token) as page:
            assert (await page.json()) == {"kind": "login", "commander": True}
            return await page.call({"command": "move", "axes": {"pan": 1}}, timeout_s=60)
    reply = asyncio.run(jog())
    assert reply["ok"], reply
    assert pan(served) == pytest.approx(41.0, abs=0.05)
    move_pan(served, 0.0)


def test_a_pages_commands_beyond_its_bound_are_refused_at_once(served):
    """Sent in one TCP segment (corked), so that the server reads them all before any
    can be answered (the daemon answers a jog in a few ms), however loaded the machine."""
    import socket

    async def many() -> list[dict]:
        async with Page(served.url, served.token) as page:
            link = page.ws.get_extra_info("socket")
            link.setsockopt(socket.IPPROTO_TCP, socket.TCP_CORK, 1)
            ids = [await page.send({"command": "move", "axes": {"pan": 0.001}})
                   for _ in range(MAX_IN_FLIGHT + 3)]
            link.setsockopt(socket.IPPROTO_TCP, socket.TCP_CORK, 0)
            replies = [await page.reply() for _ in ids]
            await page.call({"command": "stop"})
            return replies
    replies = asyncio.run(many())
    refused = [r for r in replies if not r["ok"] and "in flight" in r["error"]]
    assert len(refused) == 3, replies
    assert f"at most {MAX_IN_FLIGHT}" in refused[0]["error"]


BAD_INPUTS = ['{"command": "move", "axes": {"pan": NaN}}',
              '{"command": "move", "axes": {"pan": Infinity}}',
              '{"command": "move", "axes": {"pan": -Infinity}}',
              '{"command": "move", "axes": {"pan": 1e400}}',
              "[" * 2000 + "]" * 2000,
              '{"command": "move", "axes": [1, 2]}', "not json", "[1]"]


def test_each_bad_input_gets_one_clear_reply_and_no_traceback(served):
    before = pan(served)

    async def bad() -> tuple[list[dict], dict]:
        async with Page(served.url, served.token) as page:
            replies = []
            for text in BAD_INPUTS:
                await page.ws.send_str(text)
                replies.append(await page.reply(timeout_s=10))
            await page.ws.send_bytes(b"\x00\x01")
            replies.append(await page.reply(timeout_s=10))
            return replies, await page.call({"command": "stop"})   # still open
    replies, halt = asyncio.run(bad())
    assert len(replies) == len(BAD_INPUTS) + 1
    for text, reply in zip([*BAD_INPUTS, "binary"], replies, strict=True):
        assert not reply["ok"] and 0 < len(reply["error"]) < 200, (text, reply)
    for name in ("NaN", "Infinity", "-Infinity", "1e400"):
        assert any(f"{name} is not a finite number" in r["error"] for r in replies), name
    assert "nested too deep" in replies[4]["error"]
    assert "a jog needs axes" in replies[5]["error"]
    assert halt["ok"]
    assert pan(served) == pytest.approx(before, abs=0.01)
    served.web.poll()
    assert "Traceback" not in (served.config.parent / "web.log").read_text()


@pytest.mark.parametrize("port", ["70000", "-1", "x"])
def test_a_port_out_of_range_is_one_line(port):
    done = subprocess.run([sys.executable, "-m", "headd", "web", "--port", port], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert "Traceback" not in done.stderr and "--port" in lines[-1], done.stderr
    assert "0-65535" in lines[-1] or "whole number" in lines[-1]


def test_port_0_an_ipv6_bind_and_the_operators_token_file(served, tmp_path):
    """The fixture's headd web has --port 0: it printed the port it has. --bind ::1 is
    printed in brackets and served there; with --token-file the operator's token logs
    in, and is not printed."""
    assert served.port != 0 and served.url == f"http://127.0.0.1:{served.port}/"
    token_file = tmp_path / "token"
    token_file.write_text("the-operators-own-token-1234\n")
    log = tmp_path / "web6.log"
    web = start("web", "--config", str(served.config), "--connect", served.endpoint,
                "--port", "0", "--bind", "::1", "--token-file", str(token_file), log=log)
    try:
        url, _ = until(lambda: printed_login(log) or web.poll() is not None, 20, "printed")
        assert url.startswith("http://[::1]:") and not url.startswith("http://[::1]:0/"), url
        printed = log.read_text()
        assert "operators-own" not in printed and f"<the token in {token_file}>" in printed

        async def log_in() -> dict:
            async with Page(url, "the-operators-own-token-1234") as page:
                return await page.json()
        assert asyncio.run(log_in()) == {"kind": "login", "commander": True}
    finally:
        stop(web)


def test_a_short_token_file_is_one_line(tmp_path):
    token_file = tmp_path / "token"
    token_file.write_text("short\n")
    done = subprocess.run([sys.executable, "-m", "headd", "web", "--token-file",
                           str(token_file)], cwd=ROOT, capture_output=True, text=True,
                          timeout=60)
    assert done.returncode != 0 and "Traceback" not in done.stderr
    assert "at least 16" in done.stderr and len(done.stderr.strip().splitlines()) == 1


async def right_image_sequence(page: Page) -> int:
    """The sequence of the next right image the page is sent (headd.web.hub's format)."""
    while True:
        message = await page.ws.receive(timeout=30)
        if message.type == aiohttp.WSMsgType.BINARY and message.data[0] == 1:
            length = struct.unpack(">I", message.data[1:5])[0]
            return json.loads(message.data[5:5 + length])["sequence"]


def test_a_long_command_does_not_hold_up_the_pages_next_ones(served):
    """A command whose reply takes long (a fixate waits for its convergence) holds up
    none of the same page's next: the next is answered (the daemon's "busy") before it,
    and the page's stop ends it."""
    async def fixate_then() -> list[dict]:
        async with Page(served.url, served.token) as page:
            sequence = await right_image_sequence(page)
            await page.send({"command": "fixate_pixel", "u": 300.0, "v": 200.0,
                             "sequence": sequence})
            await asyncio.sleep(0.5)
            await page.send({"command": "move", "axes": {"pan": 1}})
            await page.send({"command": "stop"})
            return [await page.reply(timeout_s=90) for _ in range(3)]
    replies = asyncio.run(fixate_then())
    first = {r["command"]: r for r in replies[:2]}         # in either order
    assert set(first) == {"move", "stop"}, replies
    # Refused either way: busy with the fixate, or (the stop overtaking it in the daemon's
    # queue of commands) not run because the stop came after it.
    refusal = first["move"].get("error", "")
    assert not first["move"]["ok"] and ("busy" in refusal or "a stop came after" in refusal), first
    assert first["stop"]["ok"] and first["stop"]["reply"]["was"] == "fixating", first
    assert replies[2]["command"] == "fixate_pixel"         # ended by the stop


def test_the_token_is_not_written_to_the_access_log(served, tmp_path):
    """``headd -v web`` logs each request (aiohttp's access log): the token a page or a
    tool gives as ``?token=`` is not in it, the request is."""
    log = tmp_path / "web-v.log"
    web = subprocess.Popen([sys.executable, "-m", "headd", "-v", "web", "--config",
                            str(served.config), "--connect", served.endpoint, "--port", "0"],
                           cwd=ROOT, text=True, stdout=subprocess.DEVNULL,
                           stderr=open(log, "w"))
    try:
        url, token = until(lambda: printed_login(log) or web.poll() is not None, 20,
                           "printed")

        async def log_in() -> dict:
            async with Page(url, token) as page:
                return await page.json()
        assert asyncio.run(log_in()) == {"kind": "login", "commander": True}
        assert get_status(f"{url}?token={token}", url.split("/")[2]) == 200   # redirected
        text = until(lambda: (lambda t: t if 'GET /ws' in t else None)(log.read_text()),
                     10, "the access log has the websocket's request")
        assert 'GET /' in text
        assert text.count(token) == 1, text          # only where it was printed at start
    finally:
        stop(web)


def test_a_sigterm_with_a_page_open_tells_the_page_and_ends_headd_web(served, tmp_path):
    """A page open when headd web is told to stop is closed as "going away" (1001), and
    headd web ends: aiohttp otherwise waits for an open page's handler up to its shutdown
    timeout (60 s), which had headd web killed after its 10 s of grace in these tests."""
    log = tmp_path / "web.log"
    web = start("web", "--config", str(served.config), "--connect", served.endpoint,
                "--port", "0", log=log)
    try:
        url, token = until(lambda: printed_login(log) or web.poll() is not None, 20, "printed")

        async def open_then_sigterm() -> aiohttp.WSMessage:
            async with Page(url, token) as page:
                assert (await page.json())["kind"] == "login"
                web.terminate()
                while True:                  # what was on its way, then the close
                    message = await page.ws.receive(timeout=30)
                    if message.type not in (aiohttp.WSMsgType.TEXT, aiohttp.WSMsgType.BINARY):
                        return message
        message = asyncio.run(open_then_sigterm())
        assert (message.type, message.data) == (aiohttp.WSMsgType.CLOSE, 1001), message
        assert web.wait(timeout=30) == 0, log.read_text()
    finally:
        stop(web)
