"""``headd bench web``: ``headd web`` on ``headd run`` (the simulator), each in a process
of its own, under the attacks of issue 28 in turn and then all at once: a command flood
(a logged-in page sending jogs, another stops, neither reading its socket), idle
websockets that never read, and half-open HTTP requests whose headers never end. Its
resident set through each, and how long a logged-in page's stop takes to be answered
meanwhile (the page open before; and a page opened during the attack).

The attackers run in a process of their own (``python -m headd.bench.web attack ...``),
so that their work does not weigh on the stop's measurement; everything is on loopback,
every count and time bounded.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import threading
import time
from typing import Any

from headd.bench.common import end_process, free_endpoint, machine, process_memory_mb
from headd.bench.flood import _flood_status, _sample_rss, _start_flood_daemon

HEAD = "flood"
ATTACKS = ("flood", "idle", "half-open")


def _files_for(sockets: int) -> None:
    """The soft limit on open files raised to hold ``sockets`` (and some)."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    want = sockets + 256
    if soft < want:
        top = want if hard == resource.RLIM_INFINITY else min(want, hard)
        resource.setrlimit(resource.RLIMIT_NOFILE, (top, hard))


async def _logged_in(url: str, token: str | None) -> tuple[Any, Any]:
    """An aiohttp session and its page's websocket, logged in with ``token`` (None: a
    page that watches)."""
    import aiohttp

    session = aiohttp.ClientSession(cookie_jar=aiohttp.CookieJar(unsafe=True))
    try:
        if token is not None:
            async with session.get(f"{url}?token={token}", allow_redirects=False) as reply:
                if reply.status != 303:
                    raise RuntimeError(f"headd web did not take the token ({reply.status})")
        return session, await session.ws_connect(f"{url.replace('http', 'ws')}ws",
                                                 max_msg_size=0)
    except BaseException:
        await session.close()
        raise


async def _flood(url: str, token: str, command: str, count: int) -> None:
    """A logged-in page sending ``count`` ``command``s without reading (its sends wait
    once the server stops reading it): said once the first thousand are sent, and when
    all are."""
    session, ws = await _logged_in(url, token)
    request = ({"command": "move", "axes": {"pan": 0.005}} if command == "move"
               else {"command": "stop"})
    try:
        for i in range(count):
            await ws.send_str(json.dumps({**request, "id": i}))
            if i + 1 in (min(1000, count), count):
                print(json.dumps({"flood": command, "sent": i + 1}), flush=True)
        await asyncio.sleep(3600)
    finally:
        await session.close()


async def _idle(url: str, count: int) -> None:
    """``count`` websockets (without the login) that never read."""
    import aiohttp

    opened, refused = [], {}
    async with aiohttp.ClientSession() as session:
        for _ in range(count):
            try:
                opened.append(await session.ws_connect(f"{url.replace('http', 'ws')}ws",
                                                       autoping=False))
            except aiohttp.WSServerHandshakeError as err:
                refused[err.status] = refused.get(err.status, 0) + 1
            except aiohttp.ClientError as err:
                name = type(err).__name__
                refused[name] = refused.get(name, 0) + 1
        print(json.dumps({"idle_opened": len(opened), "idle_refused": refused}), flush=True)
        await asyncio.sleep(3600)


async def _half_open(host: str, port: int, count: int) -> None:
    """``count`` requests whose headers never end, each opened again once the server
    closes it; how long the server held them."""
    held: list[float] = []

    async def one() -> None:
        while True:
            t0 = time.monotonic()
            try:
                reader, writer = await asyncio.open_connection(host, port)
                writer.write(f"GET / HTTP/1.1\r\nHost: {host}:{port}\r\nX-Slow: ".encode())
                await writer.drain()
                while await reader.read(1024):
                    pass
                writer.close()
            except OSError:
                await asyncio.sleep(0.5)
            held.append(time.monotonic() - t0)
            if len(held) % count == 0:
                print(json.dumps({"half_open_held_s": round(max(held[-count:]), 2)}),
                      flush=True)
    print(json.dumps({"half_open": count}), flush=True)
    await asyncio.gather(*(one() for _ in range(count)))


def _attack_main(argv: list[str]) -> None:
    """``attack URL TOKEN KIND COUNT``: one attacker, until killed."""
    url, token, kind, count = argv[0], argv[1], argv[2], int(argv[3])
    _files_for(count)
    host, port = re.match(r"http://([^/]+):(\d+)/", url).groups()  # type: ignore[union-attr]
    if kind in ("move", "stop"):
        asyncio.run(_flood(url, token, kind, count))
    elif kind == "idle":
        asyncio.run(_idle(url, count))
    else:
        asyncio.run(_half_open(host, int(port), count))


class Attacker:
    """An attacker process, and what it printed."""

    def __init__(self, url: str, token: str, kind: str, count: int) -> None:
        self.process = subprocess.Popen([sys.executable, "-m", "headd.bench.web", "attack",
                                         url, token, kind, str(count)], text=True,
                                        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
        self.said: list[dict[str, Any]] = []
        self._ready = threading.Event()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            try:
                self.said.append(json.loads(line))
            except ValueError:
                continue
            self._ready.set()

    def wait_ready(self, timeout_s: float) -> bool:
        return self._ready.wait(timeout_s)

    def end(self) -> None:
        self.process.kill()
        self.process.wait(timeout=10)


async def _stop_latencies(url: str, token: str, times: int, page: Any) -> dict[str, Any]:
    """``times`` stops of the open ``page`` (its websocket), and one of a page opened now:
    how long each took to be answered [ms]."""
    async def stop(ws: Any, ident: str) -> float:
        t0 = time.monotonic()
        await ws.send_str(json.dumps({"command": "stop", "id": ident}))
        while True:
            message = await ws.receive(timeout=60)
            if message.type.name == "TEXT":
                reply = json.loads(message.data)
                if reply.get("kind") == "reply" and reply.get("id") == ident:
                    if not reply["ok"]:
                        raise RuntimeError(f"the stop failed: {reply['error']}")
                    return round((time.monotonic() - t0) * 1e3, 2)
            elif message.type.name != "BINARY":
                raise RuntimeError(f"the page's socket ended: {message.type.name}")

    open_page = [await stop(page, f"s{i}") for i in range(times)]
    try:
        session, ws = await asyncio.wait_for(_logged_in(url, token), 10)
        try:
            new_page: float | str = await stop(ws, "new")
        finally:
            await session.close()
    except Exception as err:              # the new page could not get in
        new_page = f"not served: {type(err).__name__} {str(err)[:80]}"
    return {"open_page_ms": open_page, "open_page_max_ms": max(open_page),
            "open_page_median_ms": statistics.median(open_page), "new_page_ms": new_page}


def _start_web(endpoint: str, tmp: str) -> tuple[subprocess.Popen[str], str, str, str]:
    """``headd web`` on the daemon: the process, its address, its token, its log."""
    log_path = os.path.join(tmp, "web.log")
    with open(log_path, "w") as log:
        web = subprocess.Popen([sys.executable, "-m", "headd", "web", "--head", HEAD,
                                "--connect", endpoint, "--port", "0"], text=True,
                               stdout=subprocess.DEVNULL, stderr=log)
    deadline = time.monotonic() + 30
    while True:
        with open(log_path) as f:
            found = re.search(r"serving (\S+) .* log in at \S+\?token=(\S+)", f.read())
        if found:
            return web, found.group(1), found.group(2), log_path
        if web.poll() is not None or time.monotonic() > deadline:
            raise RuntimeError(f"headd web did not start (exit {web.poll()}); see {log_path}")
        time.sleep(0.2)


def _phase(name: str, attackers: list[Attacker], web_pid: int, args: argparse.Namespace,
           measure: Any) -> dict[str, Any]:
    """An attack in place for ``args.seconds``: headd web's resident set through it,
    and the stops' latencies at its end."""
    timeline: list[tuple[float, float]] = []
    stop = threading.Event()
    sampler = threading.Thread(target=_sample_rss, args=(web_pid, time.monotonic(), timeline,
                                                         stop), daemon=True)
    sampler.start()
    try:
        in_place = all(a.wait_ready(60) for a in attackers)
        time.sleep(args.seconds)
        latencies = measure()
        said = [s for a in attackers for s in a.said]
    finally:
        for attacker in attackers:
            attacker.end()
        stop.set()
        sampler.join(timeout=2)
    after = process_memory_mb(web_pid)["VmRSS"]
    peak = max([rss for _, rss in timeline] + [after])
    return {"attack": name, "in_place": in_place, "attackers_said": said[-6:],
            "stop": latencies, "rss_mb_peak": round(peak, 1), "rss_mb_after": round(after, 1),
            "rss_timeline_s_mb": timeline[::4]}


def bench_web(args: argparse.Namespace) -> dict[str, Any]:
    """headd web under each attack in turn, then all at once (docstring of the module)."""
    from headd.config import ConfigError

    for name in ("jogs", "stops", "idle", "half_open"):
        if not 1 <= getattr(args, name) <= 1_000_000:
            raise ConfigError(f"--{name.replace('_', '-')} {getattr(args, name)}: allowed "
                              "is 1-1000000")
    if not 0 < args.seconds <= 600:
        raise ConfigError(f"--seconds {args.seconds:g}: allowed is (0, 600]")
    _files_for(args.idle + args.half_open)
    endpoint = free_endpoint()
    daemon, daemon_log = _start_flood_daemon(endpoint)
    tmp = os.path.dirname(daemon_log)
    web = None
    try:
        deadline = time.monotonic() + 120
        while _flood_status(endpoint, 2.0) is None:
            if daemon.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"the daemon did not start; see {daemon_log}")
            time.sleep(0.5)
        web, url, token, web_log = _start_web(endpoint, tmp)
        figures = _run_phases(web.pid, url, token, args)
        with open(web_log, "rb") as f:
            figures["web_log"] = {"tracebacks": f.read().count(b"Traceback")}
    finally:
        for process in (web, daemon):
            if process is not None:
                end_process(process)
        shutil.rmtree(tmp, ignore_errors=True)
    return figures


def _run_phases(web_pid: int, url: str, token: str, args: argparse.Namespace
                ) -> dict[str, Any]:
    loop = asyncio.new_event_loop()
    try:
        time.sleep(2.0)
        baseline = process_memory_mb(web_pid)["VmRSS"]
        session, page = loop.run_until_complete(_logged_in(url, token))

        def measure() -> dict[str, Any]:
            return loop.run_until_complete(_stop_latencies(url, token, 5, page))
        before = measure()

        def attackers(kinds: tuple[str, ...]) -> list[Attacker]:
            counts = {"move": args.jogs, "stop": args.stops, "idle": args.idle,
                      "half-open": args.half_open}
            expanded = [k for kind in kinds for k in (("move", "stop") if kind == "flood"
                                                      else (kind,))]
            return [Attacker(url, token, k, counts[k]) for k in expanded]
        phases = [_phase(kind, attackers((kind,)), web_pid, args, measure)
                  for kind in ATTACKS]
        phases.append(_phase("all at once", attackers(ATTACKS), web_pid, args, measure))
        time.sleep(args.seconds)
        after_all = process_memory_mb(web_pid)
        loop.run_until_complete(session.close())
    finally:
        loop.close()
    peak = max(p["rss_mb_peak"] for p in phases)
    worst_ms = max(p["stop"]["open_page_max_ms"] for p in phases)
    return {
        "bench": "web", "machine": machine(), "url": url,
        "attacks": {"jogs": args.jogs, "stops": args.stops, "idle_websockets": args.idle,
                    "half_open_requests": args.half_open, "seconds_each": args.seconds,
                    "open_files_soft_limit": resource.getrlimit(resource.RLIMIT_NOFILE)[0]},
        "rss_mb": {"baseline": round(baseline, 1), "peak": peak,
                   "after": round(after_all["VmRSS"], 1),
                   "vmhwm": round(after_all["VmHWM"], 1),
                   "what": "resident set of the headd web process, /proc/<pid>/status"},
        "stop_before_ms": before, "phases": phases,
        "targets": {"rss_under_200_mb": after_all["VmHWM"] < 200.0,
                    "stop_within_300_ms": worst_ms < 300.0},
    }


if __name__ == "__main__" and sys.argv[1:2] == ["attack"]:
    _attack_main(sys.argv[2:])
