"""Issue 32, item 2 (the page's parts): a click is marked and its result shown beside the
images, within a 1280x900 window; the vergence buttons say converge and diverge; the
arrows jog and Esc stops (at once, a move under way); a move-to form moves to absolute
angles at a speed. Against ``headd run`` on the simulator and ``headd web``, in
headless chromium."""

from __future__ import annotations

import time
from typing import Any

from tests.headd.web.conftest import until


def page(browser: Any, expression: str) -> Any:
    return browser.execute_script(f"return {expression};")


def pan(browser: Any) -> float | None:
    state = page(browser, "headd.known && headd.state")
    return state["axes"]["pan"]["position_deg"] if state else None


def at_rest(browser: Any) -> dict | None:
    state = page(browser, "headd.known && headd.state")
    return state if state and all(a["in_position"] for a in state["axes"].values()) else None


def test_a_click_is_marked_and_its_result_shown_beside_the_images(served, browser):
    from selenium.webdriver.common.action_chains import ActionChains

    browser.set_window_size(1280, 900)
    browser.get(f"{served.url}?token={served.token}")
    until(lambda: page(browser, "headd.known && headd.meta.right"), 20, "the live head")
    image = browser.find_element("id", "right")
    ActionChains(browser).move_to_element_with_offset(image, -60, 30).click().perform()
    click = until(lambda: page(browser, "headd.lastClick"), 5, "the click is taken")
    mark = browser.find_element("id", "mark")
    box, spot = image.rect, mark.rect
    centre = (spot["x"] + spot["width"] / 2, spot["y"] + spot["height"] / 2)
    clicked = (box["x"] + box["width"] / 2 - 60, box["y"] + box["height"] / 2 + 30)
    off = max(abs(a - b) for a, b in zip(centre, clicked, strict=True))
    assert mark.is_displayed() and off <= 2, (centre, clicked)
    until(lambda: [r for r in page(browser, "headd.replies") if r["id"] == click["id"]], 90,
          "the fixation's reply")
    result = browser.find_element("id", "click")
    assert "Z = " in result.text and " mm" in result.text, result.text
    inner = page(browser, "[window.innerWidth, window.innerHeight]")
    where = result.rect
    assert where["y"] + where["height"] <= inner[1] and where["x"] + where["width"] <= inner[0], \
        (where, inner)                            # in the window as it opens, not below
    assert where["y"] < box["y"] + box["height"] and where["x"] > box["x"] + box["width"]


def test_vergence_buttons_say_converge_and_diverge(served, browser):
    browser.get(f"{served.url}?token={served.token}")
    until(lambda: page(browser, "headd.known"), 20, "the live head")
    buttons = until(lambda: page(browser, """[...document.querySelectorAll('#jog button')]
        .map((b) => [b.textContent, b.dataset.jog])"""), 10, "the jog buttons")
    assert ["converge", "left_vergence,right_vergence+"] in buttons
    assert ["diverge", "left_vergence,right_vergence-"] in buttons


def test_the_arrows_jog_and_escape_stops_a_move_under_way(served, browser):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.keys import Keys

    browser.get(f"{served.url}?token={served.token}")
    before = until(lambda: at_rest(browser), 20, "the head at rest")["axes"]["pan"]["position_deg"]
    ActionChains(browser).send_keys(Keys.ARROW_RIGHT).perform()       # by the step, 2 deg
    until(lambda: at_rest(browser) and abs(pan(browser) - (before + 2.0)) < 0.05, 20,
          "pan follows the arrow by +2 deg")
    client = served.client()
    try:
        moving = client.session.get(f"{client.prefix}/cmd/move",
                                    payload=b'{"axes": {"pan": 60}, "speed": 0.05}', timeout=30)
        until(lambda: page(browser, "headd.state && headd.state.mode") == "moving", 10,
              "pan moves slowly toward 60")
        ActionChains(browser).send_keys(Keys.ESCAPE).perform()
        stop = until(lambda: [r for r in page(browser, "headd.replies")
                              if r["command"] == "stop"], 5, "the stop's reply")[-1]
        assert stop["ok"], stop
        list(moving)                                 # the move's reply: it has ended
        rest = until(lambda: at_rest(browser), 10, "the head stopped")
        assert rest["axes"]["pan"]["position_deg"] < 40.0, rest   # far short of 60
    finally:
        client.close()


def test_move_to_takes_absolute_angles_at_a_speed(served, browser):
    browser.get(f"{served.url}?token={served.token}")
    until(lambda: at_rest(browser), 20, "the head at rest")
    target = round(pan(browser) - 7.5, 2)
    until(lambda: browser.find_elements("id", "to-pan"), 10, "the form's axes")
    browser.find_element("id", "to-pan").send_keys(str(target))
    browser.find_element("id", "speed").clear()
    browser.find_element("id", "speed").send_keys("0.05")        # pan at 4.5 of its 90 deg/s
    t0 = time.monotonic()
    browser.find_element("id", "moveto-go").click()
    until(lambda: (s := at_rest(browser)) and abs(s["axes"]["pan"]["position_deg"] - target)
          < 0.05, 30, f"pan at {target} deg")
    took = time.monotonic() - t0
    reply = [r for r in page(browser, "headd.replies") if r["command"] == "move"][-1]
    assert reply["ok"], reply
    assert took > 1.2, took          # 7.5 deg at 4.5 deg/s: 1.7 s (at full speed, 0.1 s)


def test_the_dense_disparity_of_the_pair_is_shown_beside_the_cameras(served, browser):
    """Issue 32, item 2: a dense disparity image beside the cameras, of one live pair (a
    frame's two images), most of it measured in the simulated lab."""
    browser.get(f"{served.url}?token={served.token}")
    until(lambda: page(browser, "headd.shown.disparity.length") >= 2, 30,
          "disparity images are shown")
    shown = page(browser, "headd.disparity")
    assert shown["width"] == 512 and shown["valid"] > 0.3, shown
    size = page(browser, "[document.getElementById('disparity').width, "
                         "document.getElementById('disparity').height]")
    assert size == [512, 480]
    box, right = (browser.find_element("id", i).rect for i in ("disparity", "right"))
    assert box["x"] > right["x"] + right["width"] and box["y"] < 900   # beside, in view


def test_the_disparity_colours_nearer_red_farther_blue_and_the_unmeasured_black():
    import numpy as np

    from headd.web.disparity import coloured

    d = np.array([[10.0, -10.0, 0.0, 5.0]], np.float32)
    valid = np.array([[True, True, True, False]])
    image, span = coloured(d, valid)
    near, far, fixated, unmeasured = image[0]
    assert span == 10.0
    assert near[2] >= 120 and near[:2].max() < 60    # BGR: (dark) red
    assert far[0] >= 120 and far[1:].max() < 60      # (dark) blue
    assert fixated[1] > 200                         # green, the middle of the scale
    assert unmeasured.tolist() == [0, 0, 0]
