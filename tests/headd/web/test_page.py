"""Issue 19, Done-when 4: ``headd web`` against ``headd run`` on the simulator (real
processes on loopback), opened in a real headless browser (Debian's chromium, driven by
selenium): both images change, the axes follow a jog, and a click on the right image
fixates that point: the right camera's optical axis afterwards is the clicked pixel's
ray within 0.5 deg."""

from __future__ import annotations

import asyncio
import json
import time
from typing import Any

import pytest

from headd.bus import Client
from headd.drivers.kinematics import camera_poses, direction_angles
from headd.drivers.model import KIEL
from tests.headd.web.conftest import HEAD, close, serve_head, until
from tests.headd.web.pages import Page

# Every <img> of the page has loaded or failed: its error, and any handler of it that
# were to run, has come (an image is complete once its request has failed).
IMAGES_DONE = "[...document.images].every((i) => i.complete)"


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


def at_rest(browser: Any, axis: str, position_deg: float) -> dict | None:
    """The page's latest state, if every axis in it is in position and ``axis`` at
    ``position_deg`` (within 0.05 deg)."""
    state = page(browser, "headd.state")
    if state is None or not all(a["in_position"] for a in state["axes"].values()):
        return None
    return state if abs(state["axes"][axis]["position_deg"] - position_deg) < 0.05 else None


def test_the_page_shows_both_cameras_jogs_and_fixates_a_clicked_point(served, browser,
                                                                       tmp_path):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    endpoint = served.endpoint
    browser.get(f"{served.url}?token={served.token}")       # as headd web printed it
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
    # An image of the head at rest there: exposed after a state that says so (its joints,
    # the state read latest when it went out, are then where it stood), however long the
    # images take to come. One of the jog still on its way once showed the head elsewhere.
    rest = until(lambda: at_rest(browser, "pan", before + 2.0), 20, "pan at rest there")
    until(lambda: page(browser, "headd.meta.right.stamp") > rest["t"], 20,
          "an image taken after the head came to rest")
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

    url = served.url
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


def shown_as_known(browser: Any) -> dict[str, Any]:
    """What the page shows as known: the mode, each axis's position and flags, the
    vergence's values (anything but "unknown"), and the command buttons enabled."""
    return browser.execute_script("""
        const text = (el) => el.textContent;
        const byId = (id) => text(document.getElementById(id));
        const known = (t) => t !== "unknown";
        const shown = {};
        if (known(byId("mode"))) shown.mode = byId("mode");
        for (const row of document.querySelectorAll("#axes tr")) {
          for (const cls of [".pos", ".flags"]) {
            const t = text(row.querySelector(cls));
            if (known(t)) shown[row.id + cls] = t;
          }
        }
        for (const id of ["dc", "level", "converged"]) {
          if (known(byId(id))) shown[id] = byId(id);
        }
        const buttons = [...document.querySelectorAll("#buttons button")];
        const enabled = buttons.filter((b) => !b.disabled);
        if (enabled.length) shown.buttons = enabled.map((b) => b.textContent);
        return shown;""")


def test_with_the_daemon_gone_the_page_shows_nothing_as_known_and_no_button(browser,
                                                                           tmp_path):
    """Issue 28, defect 3 and done-when 4: once the daemon has stopped, within 2 s no
    axis, mode or vergence value is shown as known and no command button is enabled; and
    once it is back, the same page (not reloaded) shows it live again."""
    from selenium.webdriver.common.by import By

    from tests.headd.web.conftest import start, stop

    served = serve_head(tmp_path)
    try:
        browser.get(f"{served.url}?token={served.token}")
        until(lambda: browser.find_elements(By.CSS_SELECTOR, '[data-jog="pan+"]'), 20,
              "the jog buttons")
        live = until(lambda: (lambda s: s if "mode" in s and "buttons" in s
                              and "axis-pan.pos" in s else None)(shown_as_known(browser)),
                     10, "the live head is shown")
        assert live["mode"] == "idle" and "Home" in live["buttons"] and "pan +" in live["buttons"]
        stop(served.daemon)
        gone = time.monotonic()
        shown = shown_as_known(browser)
        while shown and time.monotonic() - gone < 5.0:
            time.sleep(0.05)
            shown = shown_as_known(browser)
        took = time.monotonic() - gone
        print(f"nothing shown as known {took:.2f} s after the daemon exited")
        assert not shown, shown
        assert took < 2.0, took
        assert "unknown" in browser.find_element(By.ID, "mode").text
        # A command sent all the same (a tool's) says what happened, at once.

        async def jog() -> tuple[dict, float]:
            async with Page(served.url, served.token) as ws:
                t0 = time.monotonic()
                reply = await ws.call({"command": "move", "axes": {"pan": 1}}, timeout_s=30)
                return reply, time.monotonic() - t0
        reply, took = asyncio.run(jog())
        assert not reply["ok"] and "not sent, the daemon is not answering" in reply["error"]
        assert took < 1.0, took
        # The daemon back (the same endpoint): the same page, not reloaded, shows it live.
        served.daemon = start("run", "--config", str(served.config),
                              log=tmp_path / "run-again.log")
        # The mode comes with the state, the jog buttons with the next status (asked once
        # a second): both, before the page counts as showing the daemon again.
        back = until(lambda: (lambda s: s if s.get("mode") == "idle"
                              and "pan +" in s.get("buttons", ())
                              and "axis-pan.pos" in s else None)(shown_as_known(browser)),
                     60, "the page shows the daemon again, started, with its jogs")
        assert "Home" in back["buttons"] and "pan +" in back["buttons"]
        assert back["axis-pan.pos"].endswith("°") and "homed" in back["axis-pan.flags"]
    finally:
        close(served)


def test_the_vergence_is_not_shown_as_known_once_its_loop_has_ended(served, browser):
    """Issue 28, defect 3: after a fixation, while pan moves, the page said "converged
    yes" from the fixation's last cycle. Its values are known only while the loop runs."""
    from selenium.webdriver.common.by import By

    browser.get(f"{served.url}?token={served.token}")
    until(lambda: page(browser, "headd.known"), 20, "the live head is shown")
    client = served.client()
    try:
        reply = client.call("fixate", {"azimuth_deg": 3.0, "elevation_deg": -2.0},
                            timeout_s=90)
        assert reply["point"]["z_mm"] > 0, reply
        until(lambda: page(browser, "headd.vergence && headd.vergence.converged"), 5,
              "the page had the loop's cycles, the last converged")
        moving = client.session.get(f"{client.prefix}/cmd/move",
                                    payload=b'{"axes": {"pan": 30}, "speed": 0.1}',
                                    timeout=30)
        until(lambda: page(browser, "headd.state && headd.state.mode") == "moving", 10,
              "pan moves")
        texts = {i: browser.find_element(By.ID, i).text for i in ("dc", "level", "converged")}
        assert texts == dict.fromkeys(texts, "unknown"), texts
        list(moving)                      # its reply: the move has ended
    finally:
        client.close()


def test_an_axis_name_from_the_bus_is_shown_as_text_never_run(served, browser):
    """The page shows the axes the state names: a name that is HTML (a state published
    on the bus by another than the daemon, where nothing forbids it) is shown as its
    text; its script does not run in the logged-in page (where it could command)."""
    name = '<img src=x onerror="window.injected=1">'
    row = f"document.getElementById({json.dumps('axis-' + name)})"
    browser.get(f"{served.url}?token={served.token}")
    until(lambda: page(browser, "headd.known"), 20, "the live head is shown")
    state = json.dumps({"mode": "idle", "axes": {name: {
        "position_deg": 0.0, "homed": True, "in_position": True, "fault": False}}}).encode()
    client = served.client()
    try:
        deadline = time.monotonic() + 10
        while not page(browser, f"!!{row}"):
            assert time.monotonic() < deadline, "the page shows the published axis"
            for _ in range(20):                 # between the daemon's own states
                client.session.put(f"{client.prefix}/state", state)
                time.sleep(0.005)
        assert page(browser, f"{row}.cells[0].textContent") == name
        assert page(browser, f"{row}.querySelectorAll('img').length") == 0
        until(lambda: page(browser, IMAGES_DONE), 10, "every image's load or error has come")
        assert page(browser, "window.injected") is None
    finally:
        client.close()


def test_a_gap_in_the_samples_does_not_make_old_ones_pass_as_known(served, browser):
    """What says a kind is still known is its samples' period: a 30 s gap between two
    (the daemon gone, then back) made it 9 s, and a state 1.5 s old (ten periods)
    passed as known for 27 s after. Samples that truly come every 2 s stay known."""
    browser.get(f"{served.url}?token={served.token}")
    until(lambda: page(browser, "headd.known"), 20, "the page is up")
    # ages [s] of each sample when it came, oldest first (the page's own functions)
    after_a_gap = browser.execute_script("""
        for (const age of [31.0, 30.9, 30.8, 1.5]) received("probe", age);
        return fresh("probe");""")
    assert after_a_gap is False
    slow = browser.execute_script("""
        for (let i = 10; i >= 1; i--) received("slow", 2 * i + 0.5);
        return fresh("slow");""")
    assert slow is True


def test_the_page_runs_no_script_but_its_own_and_is_framed_by_none(served, browser):
    """The page's headers: a script that got into the page (HTML put in as text by a
    bug) does not run, another site may not frame it (and make a click press its
    buttons), and it tells no site its address."""
    import urllib.request

    with urllib.request.urlopen(served.url, timeout=5) as reply:
        headers = reply.headers
    assert "frame-ancestors 'none'" in headers["Content-Security-Policy"]
    assert headers["X-Frame-Options"] == "DENY" and headers["Referrer-Policy"] == "no-referrer"
    browser.get(f"{served.url}?token={served.token}")
    until(lambda: page(browser, "headd.known"), 20, "the page is up")   # its own script runs
    browser.execute_script("""document.getElementById("reply").innerHTML =
        '<img src="x" onerror="window.injected = 1">';""")
    until(lambda: page(browser, IMAGES_DONE), 10, "the image's error has come")
    assert page(browser, "window.injected") is None


def test_a_late_state_disables_the_commands_but_not_the_stop(served, browser):
    """A state older than its staleness with the daemon still answering (its control
    loop held up, say: the head may still be moving) shows the head as unknown and
    disables the commands, but not Stop, which the daemon still answers."""
    browser.get(f"{served.url}?token={served.token}")
    until(lambda: page(browser, "headd.known"), 20, "the live head is shown")
    shown = browser.execute_script("""
        headd.received.state[0] -= 60000;          // the state last came a minute ago
        watch();
        const enabled = [...document.querySelectorAll("#buttons button")]
          .filter((b) => !b.disabled).map((b) => b.dataset.command || b.dataset.jog);
        return {enabled, mode: document.getElementById("mode").textContent,
                known: headd.known, alive: headd.alive};""")
    assert shown == {"enabled": ["stop"], "mode": "unknown", "known": False, "alive": True}
