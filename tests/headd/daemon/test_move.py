"""``cmd/move`` and ``headd move`` (issue 19, Done-when 1, the four-axis head): absolute
and relative targets for any axes, a speed, a reply at the end or at once; every
out-of-limit, unknown-axis and malformed request refused with the reason and nothing
moved; a stop ends a move; a move takes over from a running move (a jog's keys), and
from nothing else."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator

import pytest

from headd.bus import Client
from headd.bus.messages import CommandError
from headd.daemon import Daemon
from tests.conftest import headd, motion_daemon


@pytest.fixture(scope="module")
def daemon() -> Iterator[tuple[Daemon, str]]:
    with motion_daemon() as running:
        yield running


def targets(d: Daemon) -> dict[str, float]:
    return {n: a.target for n, a in d.motion.head.by_name.items()}


def wait_idle(d: Daemon, within_s: float = 30.0) -> None:
    deadline = time.monotonic() + within_s
    while d.current is not None:
        assert time.monotonic() < deadline, "the move did not end"
        time.sleep(0.02)


def test_absolute_then_relative_moves_arrive(daemon):
    d, endpoint = daemon
    client = Client("sim", endpoint)
    try:
        reply = client.call("move", {"axes": {"pan": 10.0, "tilt": -5.0}}, timeout_s=30)
        assert reply["ok"] and set(reply["axes"]) == {"pan", "tilt"}
        assert reply["axes"]["pan"]["position_deg"] == pytest.approx(10.0, abs=0.05)
        assert reply["axes"]["tilt"]["in_position"]
        reply = client.call("move", {"axes": {"pan": -2.5}, "relative": True, "speed": 0.5},
                            timeout_s=30)
        assert reply["axes"]["pan"]["position_deg"] == pytest.approx(7.5, abs=0.05)
        # The configured speed is back after a move at half of it.
        pan = d.motion.head.by_name["pan"]
        assert pan.jog_speed == pytest.approx(pan.default_speed)
        reply = client.call("move", {"axes": {"left_vergence": 3.0}, "wait": False})
        assert reply["accepted"] and reply["targets_deg"] == {"left_vergence": 3.0}
        wait_idle(d)
        assert d.motion.read_state()["left_vergence"].position_deg == pytest.approx(3.0,
                                                                                  abs=0.05)
    finally:
        client.close()


@pytest.mark.parametrize("payload,words", [
    ({"axes": {"pan": 500}}, "move: pan 500 deg is outside its soft limits [-90, 90] deg"),
    ({"axes": {"tilt": 80}, "relative": True}, "is outside its soft limits [-45, 45] deg (from "),
    ({"axes": {"roll": 1}}, "unknown axis 'roll'; this head's axes are pan, tilt"),
    ({"axes": {}}, "axes must be an object"),
    ({"axes": [1, 2]}, "axes must be an object"),
    ({"axes": {"pan": "ten"}}, "axes.pan must be a number"),
    ({"axes": {"pan": 10 ** 400}}, "must be finite"),
    ({"axes": {"pan": 1}, "speed": 0}, "speed 0 must be in (0, 1]"),
    ({"axes": {"pan": 1}, "speed": 2}, "speed 2 must be in (0, 1]"),
    # Issue 28: a speed that would never end (5e-298 deg/s) is refused: the floor is the
    # axis's soft range in 600 s (pan: 180 deg at 0.3 deg/s, 1/300 of its 90 deg/s).
    ({"axes": {"pan": 1}, "speed": 1e-300}, "speed 1e-300 is too slow for pan: at least "
     "0.003333 (its soft range in 600 s)"),
    ({"axes": {"pan": 1, "tilt": 1}, "speed": 0.003}, "too slow for pan"),
    ({"axes": {"pan": 1}, "relative": "yes"}, "relative must be true or false"),
    ({"axes": {"pan": 1}, "fast": True}, "unknown field 'fast'"),
    ({"pan": 1}, "unknown field 'pan'"),
])
def test_bad_moves_are_refused_with_the_reason_and_nothing_moves(daemon, payload, words):
    d, endpoint = daemon
    client = Client("sim", endpoint)
    before = targets(d)
    try:
        with pytest.raises(CommandError) as err:
            client.call("move", payload)
    finally:
        client.close()
    assert words in str(err.value) and str(err.value).startswith("move: ")
    assert targets(d) == before


def test_a_refusal_of_a_huge_target_echoes_it_in_few_characters(daemon):
    """Issue 28 (10): pan=1e308 was refused in 330 characters, the number written out."""
    d, endpoint = daemon
    client = Client("sim", endpoint)
    try:
        for payload in ({"axes": {"pan": 1e308}}, {"axes": {"pan": -1e308}, "relative": True}):
            with pytest.raises(CommandError) as err:
                client.call("move", payload)
            text = str(err.value)
            assert "e+308 deg" in text and "outside its soft limits" in text
            assert len(text) <= 120, text
    finally:
        client.close()


def test_a_stop_ends_a_move(daemon):
    d, endpoint = daemon
    client = Client("sim", endpoint)
    outcome: dict = {}
    try:
        mover = threading.Thread(target=lambda: outcome.update(error=_call_error(
            client, "move", {"axes": {"pan": -80.0}, "speed": 0.05})))
        mover.start()
        deadline = time.monotonic() + 10
        while d.mode.value != "moving":
            assert time.monotonic() < deadline
            time.sleep(0.01)
        Client("sim", endpoint).call("stop")
        mover.join(timeout=10)
        assert "move: stopped" in outcome["error"]
        wait_idle(d)
        pan = d.motion.wait_in_position(["pan"], timeout_s=10)["pan"]
        assert -70 < pan.position_deg < 20          # held where it stopped, not at -80
    finally:
        client.close()


def wait_mode(d: Daemon, mode: str, within_s: float = 10.0) -> None:
    deadline = time.monotonic() + within_s
    while d.mode.value != mode:
        assert time.monotonic() < deadline, f"the daemon is {d.mode.value}, not {mode}"
        time.sleep(0.005)


def in_thread(client: Client, command: str, payload: dict) -> tuple[threading.Thread, dict]:
    """``command`` called on a thread of its own; its error, once it ends, in the dict."""
    outcome: dict = {}
    thread = threading.Thread(target=lambda: outcome.update(
        error=_call_error(client, command, payload)))
    thread.start()
    return thread, outcome


def test_a_move_takes_over_from_a_running_move_counting_from_its_targets(daemon):
    d, endpoint = daemon
    client = Client("sim", endpoint)
    try:
        tilt0 = d.motion.read_state()["tilt"].position_deg
        first, outcome = in_thread(client, "move", {"axes": {"pan": -20.0}, "speed": 0.2})
        wait_mode(d, "moving")
        second = client.call("move", {"axes": {"tilt": 2.0}, "relative": True, "wait": False})
        # The axes of the move it took over from go on to their targets within this one.
        assert second["targets_deg"] == pytest.approx({"pan": -20.0, "tilt": tilt0 + 2.0})
        third = client.call("move", {"axes": {"pan": 5.0}, "relative": True, "wait": False})
        # Offsets count from where the running move sends the axes, not from where they are.
        assert third["targets_deg"] == pytest.approx({"pan": -15.0, "tilt": tilt0 + 2.0})
        first.join(timeout=10)
        assert outcome["error"] == f"move: superseded by move job {second['job']}"
        wait_idle(d)
        states = d.motion.wait_in_position(timeout_s=10)
        assert states["pan"].position_deg == pytest.approx(-15.0, abs=0.05)
        assert states["tilt"].position_deg == pytest.approx(tilt0 + 2.0, abs=0.05)
        # Past the soft limit counted from the running move's target: refused, nothing sent.
        client.call("move", {"axes": {"pan": 80.0}, "speed": 0.2, "wait": False})
        wait_mode(d, "moving")
        with pytest.raises(CommandError, match=r"^move: pan 95 deg is outside its soft limits "
                           r"\[-90, 90\] deg \(from 80 by \+15\)$"):
            client.call("move", {"axes": {"pan": 15.0}, "relative": True})
        assert targets(d)["pan"] == pytest.approx(80.0 * 200)
        client.call("stop")
        wait_idle(d)
    finally:
        client.close()


def test_a_stop_ends_a_move_and_the_move_that_took_over_from_it(daemon):
    d, endpoint = daemon
    client = Client("sim", endpoint)
    try:
        first, first_outcome = in_thread(client, "move", {"axes": {"pan": 60.0}, "speed": 0.1})
        wait_mode(d, "moving")
        second, second_outcome = in_thread(client, "move", {"axes": {"pan": 1.0},
                                                             "relative": True, "speed": 0.1})
        deadline = time.monotonic() + 10
        while not first_outcome:
            assert time.monotonic() < deadline, "the first move was not taken over"
            time.sleep(0.005)
        client.call("stop")
        second.join(timeout=10)
        first.join(timeout=10)
        assert "superseded" in first_outcome["error"]
        assert second_outcome["error"].startswith("move: stopped")
        wait_idle(d)
        pan = d.motion.wait_in_position(["pan"], timeout_s=10)["pan"].position_deg
        assert pan < 55.0                   # held where it stopped, not at 61
    finally:
        client.close()


def test_a_move_too_slow_for_the_axes_it_takes_over_is_refused_before_it_takes_over(daemon):
    """The speed floor counts every axis the move sends: a tilt move at 0.003 (tilt's floor
    is 0.0017) taking over from a pan move would send pan on at 0.27 deg/s, under its
    floor of 0.3. Refused with the reason before it takes over (on main the check was only
    the driver's, in the job: the pan move was ended and the head stopped at 3.8 deg)."""
    d, endpoint = daemon
    client = Client("sim", endpoint)
    try:
        client.call("move", {"axes": {"pan": 0.0}}, timeout_s=30)
        tilt = d.motion.head.by_name["tilt"].target
        reply = client.call("move", {"axes": {"pan": 30.0}, "speed": 0.5, "wait": False})
        wait_mode(d, "moving")
        with pytest.raises(CommandError, match=r"^move: speed 0\.003 is too slow for pan: "
                           r"at least 0\.003333"):
            client.call("move", {"axes": {"tilt": 5.0}, "speed": 0.003}, timeout_s=30)
        assert d.current is not None and d.current.id == reply["job"]     # still its move
        wait_idle(d)
        pan = d.motion.wait_in_position(["pan"], timeout_s=10)["pan"].position_deg
        assert pan == pytest.approx(30.0, abs=0.05)                      # it got there
        assert d.motion.head.by_name["tilt"].target == tilt                # never sent
    finally:
        client.close()


def test_relative_steps_add_up_exactly_not_by_the_encoders_rounding(daemon):
    d, endpoint = daemon
    client = Client("sim", endpoint)
    try:
        client.call("move", {"axes": {"right_vergence": 0.0}}, timeout_s=30)
        for _ in range(3):              # 10 deg is 1666.67 counts: each read is rounded
            client.call("move", {"axes": {"right_vergence": -10.0}, "relative": True},
                        timeout_s=30)
        with pytest.raises(CommandError, match=r"^move: right_vergence -40 deg is outside its "
                           r"soft limits \[-30, 45\] deg \(from -30 by -10\)$"):
            client.call("move", {"axes": {"right_vergence": -10.0}, "relative": True})
        # After a stop the axis has no target: from where it is.
        client.call("stop")
        where = d.motion.read_state()["right_vergence"].position_deg
        reply = client.call("move", {"axes": {"right_vergence": 5.0}, "relative": True,
                                     "wait": False})
        assert reply["targets_deg"]["right_vergence"] == pytest.approx(where + 5.0)
        wait_idle(d)
    finally:
        client.close()


def test_nothing_but_a_move_takes_over_from_a_move(daemon):
    d, endpoint = daemon
    client = Client("sim", endpoint)
    try:
        moving, outcome = in_thread(client, "move", {"axes": {"pan": -80.0}, "speed": 0.1})
        wait_mode(d, "moving")
        with pytest.raises(CommandError, match=r"home: busy \(move\); send stop first"):
            client.call("home")
        client.call("stop")
        moving.join(timeout=10)
        assert outcome["error"] == "move: stopped"
        wait_idle(d)
    finally:
        client.close()


def _call_error(client: Client, command: str, payload: dict) -> str:
    try:
        client.call(command, payload, timeout_s=30)
    except CommandError as err:
        return str(err)
    return ""


def test_headd_move_on_the_command_line(daemon):
    _, endpoint = daemon
    result = headd("move", "pan=4", "tilt=1", "--json", "--connect", endpoint)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["axes"]["pan"]["position_deg"] == pytest.approx(4, abs=0.05)
    bad = headd("move", "pan", "--connect", endpoint)
    assert bad.returncode == 2 and "expected AXIS=DEGREES" in bad.stderr
    refused = headd("move", "pan=400", "--connect", endpoint)
    assert refused.returncode == 1 and refused.stderr.count("\n") == 1
    assert "outside its soft limits" in refused.stderr


def test_a_move_that_never_settles_gives_up_after_2_s_and_twice_its_time():
    """An axis that hunts round its target, never within its in-position band: the move's
    wait ends 2 s plus twice the move's own time after it was sent, not ten times that.
    On the fast simulated clock, so the machine's speed does not count: the wait lasts
    at least that long on the clock, and what was leapt over in it (the waiting, without
    the computing and the bus, which take wall time) no longer."""
    from headd.config import parse_config
    from headd.control.history import move_seconds
    from headd.drivers.model import KIEL
    from tests.conftest import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    d = Daemon(parse_config({"zenoh": {"listen": [endpoint]}, "cameras": {"backend": "none"},
                             "daemon": {"explore_on_start": False},
                             "sim": {"time": "fast"}}))
    thread = threading.Thread(target=d.run, daemon=True)
    thread.start()
    client = None
    try:
        assert d.ready.wait(timeout=60), d.error
        client = Client("sim", endpoint)
        motion, clock = d.motion, d.clock
        pan = motion.head.by_name["pan"]
        pan.in_position_band = -1.0            # never in position
        longest = move_seconds(KIEL.axes["pan"], 9.0)   # 0.32 s: the wait gives up at 2.63
        t0, leapt0 = clock.monotonic(), clock.leapt_s
        with pytest.raises(CommandError, match=r"^move: move of pan not finished after"):
            client.call("move", {"axes": {"pan": 9.0}}, timeout_s=30)
        waited, leapt = clock.monotonic() - t0, clock.leapt_s - leapt0
        assert waited >= 2.0 + 2.0 * longest, waited
        assert leapt <= 2.0 + 2.0 * longest + 0.5, leapt
        motion.head.update()
        assert abs(pan.actual / pan.spec.counts_per_deg - 9.0) < 0.01   # it did get there
    finally:
        if client is not None:
            client.close()
        d.shutdown()
        thread.join(timeout=10)
    assert not thread.is_alive()
