"""Issue 19, Done-when 4: ``headd web`` against ``headd run`` on the simulator (real
processes on loopback), opened in a real headless browser (Debian's chromium, driven by
selenium): both images change, the axes follow a jog, and a click on the right image
fixates that point: the right camera's optical axis afterwards is the clicked pixel's
ray within 0.5 deg."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
import time
import urllib.request
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from headd.bus import Client
from headd.drivers.kinematics import camera_poses, direction_angles
from headd.drivers.model import KIEL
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


def start(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "headd", *args], cwd=ROOT, text=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def stop(process: subprocess.Popen[str]) -> None:
    process.terminate()
    try:
        process.wait(timeout=10)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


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


@pytest.fixture(scope="module")
def served(tmp_path_factory) -> Iterator[tuple[str, str]]:
    """``headd run`` (the simulator, idle, images at 5 Hz) and ``headd web`` on it: the
    daemon's endpoint and the page's address."""
    endpoint, port = f"tcp/127.0.0.1:{free_port()}", free_port()
    config = tmp_path_factory.mktemp("web") / "head.toml"
    config.write_text(f'[zenoh]\nlisten = ["{endpoint}"]\n[daemon]\nexplore_on_start = false\n'
                      "[cameras]\npublish_hz = 5.0\n")
    daemon = start("run", "--config", str(config))
    web = None
    try:
        until(lambda: idle_daemon(endpoint) or daemon.poll() is not None, 60,
              "the daemon comes up")
        assert daemon.poll() is None, daemon.stderr.read() if daemon.stderr else ""
        url = f"http://127.0.0.1:{port}/"
        web = start("web", "--config", str(config), "--connect", endpoint, "--port", str(port))
        until(lambda: page_served(url) or web.poll() is not None, 20, "the page is served")
        assert web.poll() is None, web.stderr.read() if web.stderr else ""
        yield endpoint, url
    finally:
        for process in (web, daemon):
            if process is not None:
                stop(process)


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    from headd.web.browser import BrowserMissing, headless_chromium

    try:
        chrome = headless_chromium()
    except BrowserMissing as err:
        pytest.skip(str(err))
    try:
        yield chrome
    finally:
        chrome.quit()


def page(browser: Any, expression: str) -> Any:
    return browser.execute_script(f"return {expression};")


def right_axis_direction(endpoint: str) -> tuple[float, float]:
    """The right camera's optical axis at the daemon's present joints."""
    client = Client(HEAD, endpoint)
    try:
        axes = client.call("status")["axes"]
    finally:
        client.close()
    _, right = camera_poses(KIEL, {n: a["position_deg"] for n, a in axes.items()})
    return direction_angles(right.axis)


def test_the_page_shows_both_cameras_jogs_and_fixates_a_clicked_point(served, browser,
                                                                       tmp_path):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    endpoint, url = served
    browser.get(url)
    # Both images change over time: new pairs keep coming.
    until(lambda: min(len(set(page(browser, f"headd.sequences.{s}")))
                      for s in ("left", "right")) >= 4, 15, "both images change")
    # The axes the state has, and a jog moves pan: its row follows.
    row = until(lambda: browser.find_elements(By.ID, "axis-pan"), 10, "the axes are shown")[0]
    before = float(row.get_attribute("data-position"))
    until(lambda: browser.find_elements(By.CSS_SELECTOR, '[data-jog="pan+"]'), 10,
          "the jog buttons")[0].click()
    until(lambda: abs(float(row.get_attribute("data-position")) - (before + 2.0)) < 0.05, 20,
          "pan follows the jog of +2 deg")
    time.sleep(0.5)                       # an image of the head at rest there
    # A click on the right image (on the cupboard, right of and below the centre).
    image = browser.find_element(By.ID, "right")
    ActionChains(browser).move_to_element_with_offset(image, 80, 45).click().perform()
    click = until(lambda: page(browser, "headd.lastClick"), 5, "the click is taken")
    reply = until(lambda: [r for r in page(browser, "headd.replies") if r["id"] == click["id"]],
                  90, "the fixation's reply")[0]
    assert reply["ok"], reply
    browser.save_screenshot(str(tmp_path / "web.png"))      # to look at when it fails
    # The clicked pixel's ray, from the joints of the image clicked.
    _, right = camera_poses(KIEL, click["joints_deg"])
    cam = KIEL.camera
    az, el = direction_angles(right.ray(click["u"], click["v"], cam.focal_px, cam.cx, cam.cy))
    assert reply["direction"]["azimuth_deg"] == pytest.approx(az, abs=1e-6)
    assert reply["direction"]["elevation_deg"] == pytest.approx(el, abs=1e-6)
    assert 2.0 < abs(az - before - 2.0)                     # a point off the centre
    # The head fixated it: the right camera's axis is now that ray.
    axis_az, axis_el = right_axis_direction(endpoint)
    assert abs(axis_az - az) < 0.5 and abs(axis_el - el) < 0.5, ((axis_az, axis_el), (az, el))
    assert reply["reply"]["point"]["z_mm"] > 0


def test_a_page_of_another_origin_is_refused_its_websocket(served):
    import aiohttp

    _, url = served
    ws_url = url.replace("http", "ws") + "ws"

    async def connect(origin: str | None) -> Any:
        headers = {"Origin": origin} if origin else {}
        async with aiohttp.ClientSession() as session:
            try:
                async with session.ws_connect(ws_url, headers=headers) as ws:
                    while True:              # images come as binary: the first JSON
                        message = await ws.receive(timeout=5)
                        if message.type == aiohttp.WSMsgType.TEXT:
                            return json.loads(message.data)
                        if message.type != aiohttp.WSMsgType.BINARY:
                            return message.type       # closed, or an error
            except aiohttp.WSServerHandshakeError as err:
                return err.status

    assert asyncio.run(connect("http://evil.example")) == 403
    assert isinstance(asyncio.run(connect(url.rstrip("/"))), dict)   # a JSON message came
