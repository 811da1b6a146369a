"""``headd jog``'s session against the daemon on the simulator over Zenoh loopback: keys
pressed faster than the steps end are none of them lost, and no axis is ever sent more
than two steps beyond where it is; a refusal is kept in words and what is pending dropped."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest

from headd.bus import Client
from headd.daemon import Daemon
from headd.jog import PAN, VERGENCE, JogSession, lost_after_s
from tests.conftest import motion_daemon


@pytest.fixture(scope="module")
def daemon() -> Iterator[tuple[Daemon, str]]:
    with motion_daemon() as running:
        yield running


@pytest.fixture
def session(daemon) -> Iterator[JogSession]:
    _, endpoint = daemon
    client = Client("sim", endpoint)
    jog = JogSession(client, step_deg=1.0, speed=0.1, lost_after=lost_after_s(10.0))
    jog.start()
    yield jog
    jog.stop()
    jog.close()
    client.close()


def pan_moving(d: Daemon) -> bool:
    """Whether pan's simulated mechanics still move (decelerating to a stop, say)."""
    head = d.motion.head
    head.update()
    return head.by_name["pan"].moving


def pan_now(d: Daemon) -> float:
    """Where pan is, from the simulated mechanics (not from any state jog saw)."""
    head = d.motion.head
    head.update()
    axis = head.by_name["pan"]
    return axis.actual / axis.spec.counts_per_deg


def test_keys_faster_than_the_steps_are_all_stepped_never_two_steps_ahead(daemon, session):
    d, _ = daemon
    pan0 = pan_now(d)
    for _ in range(10):
        session.jog(PAN, +1)           # at once: ten steps of 1 deg at 9 deg/s
    assert session.pending, "every key was sent at once"
    leads = []
    deadline = time.monotonic() + 20
    sent = None
    while session.pending or d.mode.value != "idle":
        assert time.monotonic() < deadline, "the steps did not all arrive"
        session.tick()
        if session.targets.get("pan") != sent:
            sent = session.targets["pan"]
            leads.append(sent - pan_now(d))
        time.sleep(0.01)
    assert len(leads) >= 3                          # sent in steps, as the axis went
    assert max(leads) <= 2 * session.step_deg + 0.01
    assert pan_now(d) == pytest.approx(pan0 + 10.0, abs=0.02)


def test_a_refused_step_is_said_in_words_and_dropped(daemon, session):
    d, _ = daemon
    session.step_deg = 10.0
    session.speed = None
    for _ in range(3):
        session.jog(VERGENCE, -1)        # inward is positive: -30 deg is the outer limit
        deadline = time.monotonic() + 10
        while session.pending or d.mode.value != "idle":
            assert time.monotonic() < deadline
            session.tick()
            time.sleep(0.01)
    session.jog(VERGENCE, -1)
    # Sent at once, or (a state of the last step's end not yet in) on a tick soon after.
    deadline = time.monotonic() + 10
    while session.pending and time.monotonic() < deadline:
        session.tick()
        time.sleep(0.01)
    assert session.message == ("move: left_vergence -40 deg is outside its soft limits "
                               "[-30, 45] deg (from -30 by -10)")
    assert not session.pending
    # Where the last move that was taken sent them, still.
    assert session.targets == pytest.approx({"left_vergence": -30.0, "right_vergence": -30.0},
                                            abs=1e-9)
    assert session.limits["left_vergence"] == (-30.0, 45.0)


def test_a_stop_forgets_the_steps_pressed_so_no_tick_after_it_moves_an_axis(daemon, session):
    """Steps still pending at a stop are dropped with it: kept, the next tick would send
    them once the stopped head is idle, with no key pressed."""
    d, _ = daemon
    for _ in range(5):
        session.jog(PAN, +1)           # one step sent at 9 deg/s, four pending behind it
    session.stop()
    deadline = time.monotonic() + 10
    # Idle, and pan at rest: a stop decelerates, so the axis may still be coasting to its
    # stop when the mode reads idle.
    while d.mode.value != "idle" or pan_moving(d):
        assert time.monotonic() < deadline, "the stop did not end the move"
        time.sleep(0.01)
    stopped_at = pan_now(d)
    time.sleep(0.3)                    # a state of the idle head reaches the session
    for _ in range(50):                # 0.5 s of ticks, no key pressed
        session.tick()
        time.sleep(0.01)
    assert d.mode.value == "idle"
    assert pan_now(d) == pytest.approx(stopped_at, abs=1e-6)
