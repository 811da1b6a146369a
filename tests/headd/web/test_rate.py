"""Issue 32, item 1 and done-when 1: the page's images are its own stream, at the rate it
asks for up to the camera's, whatever ``cameras.publish_hz`` is (here 2, the default),
and the page shows the rate it measures; slow or sparing pages get fewer; headd web
takes the daemon's live images only while a page wants them. And the depth map a page
opens on is the daemon's, measured before headd web or the page came.

Against ``headd run`` on the simulator (25 fps) and ``headd web``, real processes on
loopback, in headless chromium."""

from __future__ import annotations

import asyncio
import re
import time
from typing import Any

import aiohttp
import pytest
import zenoh

from headd.bus import Client
from tests.headd.web.conftest import HEAD, close, serve_head, until
from tests.headd.web.pages import Page

PUBLISH_HZ = 2.0          # cameras.publish_hz's default: what the page was held to
# The bound is 15 a second per camera over 20 s (measured for the report, at
# 20-23 on this 2-core machine under load); the test's, over 5 s, is what a page held to
# publish_hz cannot reach and a loaded machine still passes (the suite's run once gave 7.7).
MIN_PAGE_FPS = 2.5 * PUBLISH_HZ
WINDOW_S = 5.0


def page(browser: Any, expression: str) -> Any:
    return browser.execute_script(f"return {expression};")


def fixate_twice(endpoint: str) -> None:
    """Two depth points measured before headd web starts."""
    client = Client(HEAD, endpoint)
    try:
        for az in (-4.0, 6.0):
            client.call("fixate", {"azimuth_deg": az, "elevation_deg": 2.0}, timeout_s=90)
    finally:
        client.close()


@pytest.fixture(scope="module")
def measured(tmp_path_factory):
    s = serve_head(tmp_path_factory.mktemp("rate"), publish_hz=PUBLISH_HZ,
                   before_web=fixate_twice)
    try:
        yield s
    finally:
        close(s)


def test_the_page_shows_each_camera_at_the_camera_rate_not_publish_hz(measured, browser):
    browser.get(f"{measured.url}?token={measured.token}")
    until(lambda: page(browser, "headd.imageHz"), 20, "the server grants the page's rate")
    until(lambda: all(page(browser, f"headd.shown.{s}.length") > 10 for s in ("left", "right")),
          20, "images come")
    time.sleep(WINDOW_S)
    for side in ("left", "right"):
        fps = page(browser, f"headd.rate('{side}', {WINDOW_S * 1000})")
        assert fps >= MIN_PAGE_FPS, (side, fps)
        width, height = page(browser, f"[headd.meta.{side}.width, headd.meta.{side}.height]")
        assert (width, height) == (512, 480)
        shown = re.match(r"([\d.]+) fps", page(browser, f"$('{side}-rate').textContent"))
        assert shown and float(shown.group(1)) >= MIN_PAGE_FPS, shown


async def _images_at(url: str, token: str, hz: float | None, seconds: float) -> dict[str, Any]:
    """The images a second a page received over ``seconds``, having asked ``hz`` (None:
    asked nothing), and the server's reply."""
    async with Page(url, token) as p:
        reply = None if hz is None else await p.call({"command": "images", "hz": hz})
        count, t_end = 0, None
        t0 = time.monotonic()
        while time.monotonic() - t0 < seconds:
            try:
                message = await p.ws.receive(timeout=0.5)
            except TimeoutError:
                continue
            if message.type == aiohttp.WSMsgType.BINARY and message.data[0] == 0:   # left
                count += 1
                t_end = time.monotonic()
        return {"hz": count / seconds, "reply": reply, "last": t_end}


def test_each_page_gets_the_rate_it_asks_for_and_a_bad_rate_is_refused(measured):
    async def run() -> tuple[dict[str, Any], ...]:
        return await asyncio.gather(_images_at(measured.url, measured.token, 4.0, 4.0),
                                    _images_at(measured.url, None, 25.0, 4.0),
                                    _images_at(measured.url, None, 0, 3.0))
    slow, fast, none = asyncio.run(run())
    assert slow["reply"]["ok"] and slow["reply"]["reply"]["image_hz"] == 4.0
    assert 1.5 <= slow["hz"] <= 4.0 + 0.5, slow         # fewer, never more than asked
    assert fast["reply"]["ok"] and fast["hz"] > 1.5 * slow["hz"], (fast, slow)  # a watcher too
    assert none["reply"]["ok"] and none["hz"] <= 2 / 3.0, none    # perhaps one on its way

    async def bad() -> dict[str, Any]:
        async with Page(measured.url, measured.token) as p:
            return await p.call({"command": "images", "hz": "fast"})
    refused = asyncio.run(bad())
    assert not refused["ok"] and "hz must be a number" in refused["error"], refused


def _live_subscribed(endpoint: str) -> bool:
    """Whether anyone (headd web) subscribes to the left camera's live images."""
    config = zenoh.Config()
    config.insert_json5("mode", '"client"')
    config.insert_json5("connect/endpoints", f'["{endpoint}"]')
    config.insert_json5("scouting/multicast/enabled", "false")
    with zenoh.open(config) as session:
        publisher = session.declare_publisher(f"headd/{HEAD}/@live/camera/left")
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline and not publisher.matching_status.matching:
            time.sleep(0.05)
        return publisher.matching_status.matching


def test_the_live_images_are_taken_only_while_a_page_wants_them(measured, browser):
    browser.get("about:blank")                   # the other tests' page closed
    until(lambda: not _live_subscribed(measured.endpoint), 10,
          "no page open: headd web takes no live images (the daemon encodes none)")

    async def open_page() -> bool:
        async with Page(measured.url, None) as p:
            await p.json()                          # the login: the page is counted
            return await asyncio.to_thread(_live_subscribed, measured.endpoint)
    assert asyncio.run(open_page())
    until(lambda: not _live_subscribed(measured.endpoint), 10, "taken no more once it closed")


def test_the_depth_map_lists_the_daemons_points_within_a_second_of_opening(measured, browser):
    client = Client(HEAD, measured.endpoint)
    try:
        cells = client.call("map")["map"]["cells"]
    finally:
        client.close()
    assert len(cells) == 2                       # the two fixations before headd web came
    browser.get(f"{measured.url}?token={measured.token}")
    opened = time.monotonic()
    shown = until(lambda: page(browser, "headd.map && headd.map.cells.length") == 2, 5,
                  "the page lists the daemon's points")
    assert shown and time.monotonic() - opened < 1.0 + 0.5    # polled every 0.1 s
    info = browser.find_element("id", "map-info").text
    assert info.startswith("2 cells"), info
    csv = page(browser, "headd.exports.csv").splitlines()
    assert csv[0].startswith("azimuth_deg,elevation_deg,range_mm")
    rows = sorted(tuple(float(x) for x in line.split(",")[:3]) for line in csv[1:])
    assert rows == sorted((c["azimuth_deg"], c["elevation_deg"], c["z_mm"]) for c in cells)
    ply = page(browser, "headd.exports.ply").splitlines()
    assert "element vertex 2" in ply and ply[ply.index("end_header") + 1:].__len__() == 2


def test_hovering_over_a_point_of_the_map_shows_its_values(measured, browser):
    from selenium.webdriver.common.action_chains import ActionChains

    browser.get(f"{measured.url}?token={measured.token}")
    until(lambda: page(browser, "headd.map && headd.map.cells.length") == 2, 5, "the map")
    for canvas_id in ("map", "map-elevation"):
        dot = page(browser, f"headd.mapDots.filter((d) => d[0] === '{canvas_id}')[0]")
        canvas = browser.find_element("id", canvas_id)
        browser.execute_script("arguments[0].scrollIntoView({block: 'center'});", canvas)
        size = canvas.size                        # CSS size = its pixels: no scaling
        ActionChains(browser).move_to_element_with_offset(
            canvas, int(dot[1] - size["width"] / 2), int(dot[2] - size["height"] / 2)).perform()
        cell = dot[3]
        text = until(lambda: (lambda t: t if "range" in t else None)(
            browser.find_element("id", "map-hover").text), 3, "the values shown")
        assert f"range {cell['z_mm']:.0f} mm" in text, text
        assert f"elevation {cell['elevation_deg']:.1f}" in text, text
