"""The driver interface's own bookkeeping, on the in-process simulated controller."""

from __future__ import annotations

import re

import numpy as np
import pytest

from headd.drivers.errors import ImplausibleStateError, LimitError
from headd.drivers.interface import check_soft_limit, clamped_to_soft_limits
from headd.drivers.model import KIEL
from headd.sim.backend import SimController
from headd.sim.clock import SimClock
from headd.sim.mechanics import SimHead


class Stop(Exception):
    pass


def test_a_reset_after_a_homing_whose_wait_was_cancelled_is_still_noticed():
    clock = SimClock()
    head = SimHead(KIEL, clock, power_on_deg={"pan": 5.0})
    ctl = SimController(KIEL, clock=clock, head=head)
    ctl.open()
    ctl.activate()
    ctl.home()

    def cancel() -> None:
        raise Stop

    with pytest.raises(Stop):
        ctl.wait_homed(timeout_s=30.0, check=cancel)      # the wait is given up at once...
    clock.advance(30.0)                                   # ...but the homing completes
    assert all(s.homed for s in ctl.read_state().values())
    head.reset()                                          # later, the controller resets
    ctl.read_state()
    assert ctl.resets_detected == 1


def _homed_sim(margin: float = 5.0, power_on: dict | None = None
               ) -> tuple[SimController, SimHead, SimClock]:
    clock = SimClock()
    head = SimHead(KIEL, clock, power_on_deg=power_on or {})
    ctl = SimController(KIEL, clock=clock, head=head, position_margin_deg=margin)
    ctl.open()
    ctl.activate()
    ctl.home()
    ctl.wait_homed(timeout_s=30.0)
    return ctl, head, clock


def test_a_position_beyond_the_soft_limits_and_margin_is_refused_and_not_kept():
    ctl, head, clock = _homed_sim(margin=3.0)
    tilt = head.by_name["tilt"]
    good = ctl.read_state()
    tilt.offset = -47.5 * 200          # the encoder says 47.5 deg: 2.5 past, within 3
    clock.advance(1.0)
    assert ctl.read_state()["tilt"].position_deg == pytest.approx(47.5)
    tilt.offset = -48.5 * 200
    clock.advance(1.0)
    with pytest.raises(ImplausibleStateError, match=r"tilt reads 48\.500 deg, more than "
                       r"motion\.position_margin_deg = 3 deg beyond its soft limits \[-45, 45\]"):
        ctl.read_state()
    assert ctl.last_state["tilt"].position_deg == pytest.approx(47.5)   # the last good one
    assert ctl.last_state["pan"] == good["pan"]


def test_a_jump_faster_than_the_axis_moves_is_refused_until_the_reads_agree_again():
    ctl, head, clock = _homed_sim()
    pan = head.by_name["pan"]
    ctl.read_state()
    clock.advance(0.01)
    pan.offset = -20.0 * 200           # 20 deg in 10 ms: pan moves at most 90 deg/s
    with pytest.raises(ImplausibleStateError, match=r"pan reads 20\.000 deg, 20\.000 deg from "
                       r"0\.000 deg read 0\.010 s before: faster than its 90 deg/s"):
        ctl.read_state()
    assert ctl.last_state["pan"].position_deg == 0.0
    clock.advance(0.2)                 # 1.25 x 90 deg/s x 0.21 s + 5 deg > 20 deg
    assert ctl.read_state()["pan"].position_deg == pytest.approx(20.0)


@pytest.mark.parametrize("sign", [+1, -1])
def test_a_jump_just_past_the_reach_is_refused_either_way_and_one_within_it_taken(sign):
    ctl, head, clock = _homed_sim()
    pan = head.by_name["pan"]
    ctl.read_state()
    clock.advance(0.01)                # reach: 1.25 x 90 deg/s x 0.01 s + 5 deg = 6.125 deg
    pan.offset = -sign * 6.3 * 200
    with pytest.raises(ImplausibleStateError, match=rf"pan reads {sign * 6.3:.3f} deg, "
                       r"6\.300 deg from 0\.000 deg read 0\.010 s before"):
        ctl.read_state()
    assert ctl.last_state["pan"].position_deg == 0.0
    pan.offset = -sign * 5.9 * 200     # within the reach of the same read 0.01 s before
    assert ctl.read_state()["pan"].position_deg == pytest.approx(sign * 5.9)
    assert ctl.last_state["pan"].position_deg == pytest.approx(sign * 5.9)


def test_homing_and_resets_move_the_reported_zero_without_a_fault():
    # Powered up 80 deg off the switch: it reads 0, then -80 while it homes, then 0 homed.
    ctl, head, clock = _homed_sim(power_on={"pan": 80.0, "tilt": -40.0})
    assert all(s.homed for s in ctl.read_state().values())
    ctl.move({"pan": 60.0})
    ctl.wait_in_position(["pan"], timeout_s=10.0)
    head.reset()                       # reads 0 at once, 60 deg from the last read
    assert ctl.read_state()["pan"].position_deg == 0.0
    # Not homed, a reading counts from power-up: anywhere within the travel is possible.
    pan = head.by_name["pan"]
    pan.offset = pan.actual + 175.0 * 200
    clock.advance(0.001)
    assert ctl.read_state()["pan"].position_deg == pytest.approx(-175.0)
    pan.offset = pan.actual + 195.0 * 200    # more than 180 deg travel and twice 5 deg
    with pytest.raises(ImplausibleStateError, match="not homed"):
        ctl.read_state()


# ---- what the interface lets through to a backend ---------------------------------------
def lines_since(server, count: int) -> list[bytes]:
    """What reached the simulated controller after its first ``count`` lines."""
    return list(server.lines)[count - server.line_count:] if server.line_count > count else []


@pytest.mark.parametrize("setter,key,value", [
    ("set_speed", "speed_deg_s", -1000.0), ("set_speed", "speed_deg_s", 0.0),
    ("set_speed", "speed_deg_s", -1e-9), ("set_acceleration", "accel_deg_s2", -1e6),
    ("set_acceleration", "accel_deg_s2", 0.0)])
def test_a_rate_that_is_not_positive_is_refused_before_anything_is_sent(
        homed_trc, pmac_server, sim_head, setter, key, value):
    """-1000 deg/s against pan's 90 went out as I122=200 (1000 deg/s): the backends send
    the magnitude."""
    pan = sim_head.by_name["pan"]
    rates = pan.jog_speed, pan.jog_accel
    count = pmac_server.line_count
    with pytest.raises(LimitError, match=rf"pan {key} {re.escape(f'{value:g}')} is outside \(0, "):
        getattr(homed_trc, setter)({"pan": value})
    assert lines_since(pmac_server, count) == []
    assert (pan.jog_speed, pan.jog_accel) == rates


@pytest.mark.parametrize("value", [1e-300, 0.2999])
def test_a_speed_below_the_floor_is_refused_before_anything_is_sent(
        homed_trc, pmac_server, sim_head, value):
    """Issue 28 (6): 1e-300 deg/s went out as I122=0.000... in 300 digits, a move that
    never ends. Pan's floor is its soft range (180 deg) in 600 s: 0.3 deg/s."""
    pan = sim_head.by_name["pan"]
    speed = pan.jog_speed
    count = pmac_server.line_count
    with pytest.raises(LimitError, match=r"pan speed_deg_s .* is below its floor 0\.3 \(its "
                       r"soft range in 600 s\)"):
        homed_trc.set_speed({"pan": value})
    assert lines_since(pmac_server, count) == []
    assert pan.jog_speed == speed
    homed_trc.set_speed({"pan": 0.3})                     # the floor itself is allowed
    assert pan.jog_speed == pytest.approx(0.3 * 200 / 1e3)


@pytest.mark.parametrize("value", [True, False, np.bool_(True)])
def test_a_bool_is_not_a_number_of_degrees(homed_trc, pmac_server, sim_head, value):
    count = pmac_server.line_count
    for call in (homed_trc.move, homed_trc.move_relative, homed_trc.set_speed):
        with pytest.raises(LimitError, match="pan: .* is not a number"):
            call({"pan": value})
    assert lines_since(pmac_server, count) == []
    assert sim_head.by_name["pan"].target == 0.0


def test_a_move_to_exactly_a_soft_limit_is_sent(homed_trc, pmac_server, sim_head):
    left, right = KIEL.axes["left_vergence"], KIEL.axes["right_vergence"]
    for a, b in ((left.max_deg, right.min_deg), (left.min_deg, right.max_deg)):
        homed_trc.move({"left_vergence": a, "right_vergence": b})
        assert pmac_server.lines[-1] == (f"#3J={round(a / 0.006)} #4J={round(b / 0.006)}"
                                         .encode())
        states = homed_trc.wait_in_position(["left_vergence", "right_vergence"])
        assert states["left_vergence"].position_deg == pytest.approx(a, abs=0.006)
        assert states["right_vergence"].position_deg == pytest.approx(b, abs=0.006)
        assert states["left_vergence"].limit is None and states["right_vergence"].limit is None
        assert sim_head.by_name["left_vergence"].actual == pytest.approx(a / 0.006, abs=1)


@pytest.mark.parametrize("how", ["close", "reconnect"])
@pytest.mark.parametrize("case", ["just-sent", "stuck"])
def test_close_and_reconnect_stop_an_axis_that_reads_still_but_is_not_in_position(how, case):
    """Velocity 0 is not at rest: a move sent a moment ago has not started, a stuck axis's
    encoder does not turn while its trajectory goes on."""
    ctl, head, clock = _homed_sim()
    tilt = head.by_name["tilt"]
    tilt.faults.stuck = case == "stuck"
    ctl.move({"tilt": 30.0})
    if tilt.faults.stuck:
        clock.advance(0.05)         # the trajectory 0.45 deg on, 0.9 once it has stopped
    state = ctl.read_state()["tilt"]
    assert state.velocity_deg_s == 0.0 and not state.in_position and state.enabled
    getattr(ctl, how)()
    clock.advance(2.0)
    with head.lock:
        head.update()
        assert not tilt.moving and not tilt.fatal_following_error
        assert tilt.target < 1.0 * 200 and tilt.actual < 1.0 * 200      # not 30 deg


@pytest.mark.parametrize("value,shown", [
    (95.0, "95"), (-90.00001, "-90.00001"), (90.0 + 1e-12, "90.000000000001"),
    (1e308, "1e+308"), (-1e308, "-1e+308")])
def test_the_one_soft_limit_check_names_the_axis_the_value_and_the_limits(value, shown):
    """Issue 30: one check, one message (the daemon, the loop, the bus and the calibration
    quote it); a value a hair beyond a limit does not read as the limit, a huge one is
    short."""
    pan = KIEL.axes["pan"]
    with pytest.raises(LimitError) as err:
        check_soft_limit(pan, value)
    assert str(err.value) == f"pan {shown} deg is outside its soft limits [-90, 90] deg"
    assert err.value.axis == "pan"
    assert check_soft_limit(pan, 90.0) == 90.0 and check_soft_limit(pan, -90) == -90.0
    with pytest.raises(LimitError, match="pan: nan is not a finite number"):
        check_soft_limit(pan, float("nan"))
    # A caller that clamps (the daemon's fixate turns the head toward an azimuth) clamps
    # to the limits the check checks.
    assert clamped_to_soft_limits(pan, value) == (90.0 if value > 0 else -90.0)
    assert clamped_to_soft_limits(pan, 12.5) == 12.5


def test_a_move_beyond_a_soft_limit_is_refused_in_the_one_message_and_nothing_moves(
        homed_trc, pmac_server, sim_head):
    count = pmac_server.line_count
    targets = {n: a.target for n, a in sim_head.by_name.items()}
    for move in (lambda: homed_trc.move({"tilt": 1.0, "pan": 95.0}),
                 lambda: homed_trc.move_relative({"pan": 95.0})):
        with pytest.raises(LimitError) as err:
            move()
        assert str(err.value) == "pan 95 deg is outside its soft limits [-90, 90] deg"
    assert lines_since(pmac_server, count) == []
    assert {n: a.target for n, a in sim_head.by_name.items()} == targets
