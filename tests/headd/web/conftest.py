"""``headd run`` (the simulator) and ``headd web`` on it as real processes on loopback,
for the page's tests; a page logged in as a person would: with the token ``headd web``
printed at start."""

from __future__ import annotations

import re
import subprocess
import sys
import time
import urllib.request
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from headd.bench.common import end_process
from headd.bus import Client
from tests.conftest import ROOT, free_port

HEAD = "sim"


def until(what: Callable[[], Any], timeout_s: float, why: str) -> Any:
    """``what()`` once it is truthy, within ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = what()
        if value:
            return value
        assert time.monotonic() < deadline, why
        time.sleep(0.1)


def start(*args: str, log: Path | None = None) -> subprocess.Popen[str]:
    err = open(log, "w") if log is not None else subprocess.DEVNULL
    return subprocess.Popen([sys.executable, "-m", "headd", *args], cwd=ROOT, text=True,
                            stdout=subprocess.DEVNULL, stderr=err)


def stop(process: subprocess.Popen[str]) -> None:
    end_process(process, 10.0)


def idle_daemon(endpoint: str) -> bool:
    try:
        client = Client(HEAD, endpoint, wait_s=0.5)
    except Exception:                   # not listening yet
        return False
    try:
        return client.call("status", timeout_s=1.0)["mode"] == "idle"
    except Exception:
        return False
    finally:
        client.close()


def page_served(url: str) -> bool:
    try:
        with urllib.request.urlopen(url, timeout=1.0) as reply:
            return reply.status == 200
    except OSError:
        return False


@dataclass
class Served:
    """The daemon's endpoint, the page's address and its login token, the processes."""

    endpoint: str
    url: str
    token: str
    daemon: subprocess.Popen[str]
    web: subprocess.Popen[str]
    config: Path

    @property
    def port(self) -> int:
        return int(self.url.rsplit(":", 1)[1].strip("/"))

    def client(self) -> Client:
        return Client(HEAD, self.endpoint)


def printed_login(log: Path) -> tuple[str, str] | None:
    """The address and token headd web printed at start, once it has."""
    found = re.search(r"serving (\S+) .* log in at \S+\?token=(\S+)", log.read_text())
    return (found.group(1), found.group(2)) if found else None


def serve_head(tmp: Path, *web_args: str, publish_hz: float = 5.0,
               before_web: Callable[[str], None] | None = None) -> Served:
    """``headd run`` on the simulator (idle, images on ``camera/<side>`` at
    ``publish_hz``) and ``headd web`` on it (``--port 0``: the port it prints), started
    after ``before_web(endpoint)``."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    config = tmp / "head.toml"
    config.write_text(f'[zenoh]\nlisten = ["{endpoint}"]\n[daemon]\nexplore_on_start = false\n'
                      f"[cameras]\npublish_hz = {publish_hz}\n")
    daemon = start("run", "--config", str(config), log=tmp / "run.log")
    web = None
    try:
        until(lambda: idle_daemon(endpoint) or daemon.poll() is not None, 60,
              "the daemon comes up")
        assert daemon.poll() is None, (tmp / "run.log").read_text()
        if before_web is not None:
            before_web(endpoint)
        log = tmp / "web.log"
        web = start("web", "--config", str(config), "--connect", endpoint, "--port", "0",
                    *web_args, log=log)
        url, token = until(lambda: printed_login(log) or web.poll() is not None, 20,
                           "headd web prints its address")
        assert web.poll() is None, log.read_text()
        until(lambda: page_served(url), 20, "the page is served")
        return Served(endpoint, url, token, daemon, web, config)
    except BaseException:
        for process in (web, daemon):
            if process is not None:
                stop(process)
        raise


def close(served: Served) -> None:
    for process in (served.web, served.daemon):
        stop(process)


def start_pose(served: Served) -> dict[str, float]:
    """Where the daemon has each axis (a fresh one: where it homed)."""
    client = served.client()
    try:
        return {name: axis["position_deg"] for name, axis in client.call("status")["axes"].items()}
    finally:
        client.close()


def put_back(served: Served, pose: dict[str, float]) -> None:
    """The head at rest at ``pose``, idle: as a module's tests found a fresh daemon."""
    client = served.client()
    try:
        client.call("stop", timeout_s=30)
        client.call("move", {"axes": pose}, timeout_s=60)     # answered once it has ended
        until(lambda: (lambda s: s["mode"] == "idle" and all(
            abs(s["axes"][n]["position_deg"] - deg) < 0.05 and s["axes"][n]["in_position"]
            for n, deg in pose.items()))(client.call("status")), 30,
              f"the head back at rest at {pose}")
    finally:
        client.close()


@pytest.fixture(scope="session")
def served_once(tmp_path_factory) -> Iterator[tuple[Served, dict[str, float]]]:
    """A daemon and headd web on it, started once for the web modules a worker runs (each
    start is ~9 s of a daemon homing and a page being served), and its start pose."""
    s = serve_head(tmp_path_factory.mktemp("web"))
    try:
        yield s, start_pose(s)
    finally:
        close(s)


@pytest.fixture(scope="module")
def served(served_once) -> Served:
    """The worker's daemon and headd web, for a module's tests: the head put back where
    it started, at rest and idle, so that what a module before did (a jog, a fixation, a
    slow move stopped part way) is not what this one starts from."""
    s, pose = served_once
    put_back(s, pose)
    return s


@pytest.fixture(scope="module")
def own_served(tmp_path_factory) -> Iterator[Served]:
    """A daemon and headd web of a module's own, for the tests that need what the shared
    one has not: an empty depth map (a fixation of another module's near a pixel made a
    later fixate there converge at once) and a web log of this module's alone."""
    s = serve_head(tmp_path_factory.mktemp("own"))
    try:
        yield s
    finally:
        close(s)


@pytest.fixture(scope="session")
def chromium() -> Iterator[tuple[Any, dict[str, int]]]:
    """One headless chromium for the web modules a worker runs (~2 s a start), and its
    window's size as it opened."""
    from headd.web.browser import BrowserMissing, headless_chromium

    try:
        chrome = headless_chromium()
    except BrowserMissing as err:
        pytest.skip(str(err))
    try:
        yield chrome, chrome.get_window_size()
    finally:
        chrome.quit()


@pytest.fixture
def browser(chromium) -> Iterator[Any]:
    """The worker's chromium for a test, left as a fresh one: on no page (so no page of
    it stays connected to a server), no cookie, the window at the size it opened at."""
    chrome, size = chromium
    try:
        yield chrome
    finally:
        chrome.get("about:blank")
        chrome.delete_all_cookies()
        chrome.set_window_size(size["width"], size["height"])
