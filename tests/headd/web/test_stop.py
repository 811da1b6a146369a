"""Issue 28, defect 1 and done-when 2 (the page's part): a page's stop waits for nothing
in ``headd web``. While one page has thousands of jogs sent and unread, or floods stops
without reading, another page's stop is answered within 0.3 s and the axes stop within
their deceleration: the jogs queued behind it do not run. Real processes (``headd run``
on the simulator, ``headd web``, the flooding page in a process of its own) on
loopback."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Iterator
from contextlib import contextmanager

import pytest

from headd.bench.web import Attacker
from headd.config import load_config
from tests.headd.web.conftest import Served, until
from tests.headd.web.pages import Page
from tests.headd.web.test_access import move_pan, pan

STOP_ANSWERED_S = 0.3            # the bound


@contextmanager
def flooding(served: Served, command: str, count: int, sent: int) -> Iterator[None]:
    """A logged-in page in another process (``headd bench web``'s) that sends ``count``
    ``command``s and never reads, from the moment it has ``sent`` of them."""
    flood = Attacker(served.url, served.token, command, count)
    try:
        until(lambda: any(s.get("sent") == sent for s in flood.said)
              or flood.process.poll() is not None, 120, f"the page sends {sent} {command}s")
        assert flood.process.poll() is None, f"the flooding page ended ({flood.process.poll()})"
        yield
    finally:
        flood.end()


def stop_while(served: Served, command: str, count: int, sent: int
               ) -> tuple[float, dict, float, float]:
    """Another page's stop, sent while a page floods: how long its reply took, the reply,
    pan when it came and pan 2 s later."""
    async def second_page() -> tuple[float, dict, float, float]:
        async with Page(served.url, served.token) as page:
            assert (await page.json())["commander"]
            loop = asyncio.get_running_loop()
            with flooding(served, command, count, sent):
                await asyncio.sleep(0.5)
                t0 = time.monotonic()
                reply = await page.call({"command": "stop"}, timeout_s=120)
                took = time.monotonic() - t0
                at_stop = await loop.run_in_executor(None, pan, served)
                await asyncio.sleep(2.0)
                later = await loop.run_in_executor(None, pan, served)
            return took, reply, at_stop, later
    return asyncio.run(second_page())


def deceleration_deg(served: Served) -> float:
    axis = load_config(str(served.config)).model.axes["pan"]
    return axis.speed_deg_s ** 2 / (2 * axis.accel_deg_s2)


def test_a_stop_is_answered_at_once_while_another_page_has_thousands_of_jogs(served):
    move_pan(served, -10.0)
    took, reply, at_stop, later = stop_while(served, "move", 3000, 3000)
    print(f"stop answered in {took * 1e3:.1f} ms; pan {at_stop:.3f} then {later:.3f}")
    assert reply["ok"] and reply["reply"]["stopped"], reply
    assert took < STOP_ANSWERED_S, took
    assert abs(later - at_stop) <= deceleration_deg(served)
    # The 3,000 jogs of 0.005 deg (15 deg) did not run after it: only those in flight.
    assert later < -10.0 + 0.5, later
    move_pan(served, 0.0)


def test_a_stop_is_answered_at_once_while_another_page_floods_stops(served):
    took, reply, at_stop, later = stop_while(served, "stop", 200_000, 1000)
    print(f"stop answered in {took * 1e3:.1f} ms while another page floods stops")
    assert reply["ok"] and reply["reply"]["stopped"], reply
    assert took < STOP_ANSWERED_S, took
    assert later == pytest.approx(at_stop, abs=0.01)
