"""The simulated head's mechanics on lockstep time."""

from __future__ import annotations

import itertools
import math

import pytest

from headd.drivers import pmac
from headd.drivers.model import KIEL
from headd.sim.clock import SimClock
from headd.sim.mechanics import SimCommandError, SimHead


def _run(head: SimHead, clock: SimClock, seconds: float, dt: float = 0.001):
    """Advance time, recording (t, position, velocity) of the pan axis."""
    axis = head.by_name["pan"]
    trace = []
    for _ in range(int(round(seconds / dt))):
        clock.advance(dt)
        head.update()
        trace.append((clock.monotonic(), axis.actual, axis.vel))
    return trace


def test_trapezoid_respects_speed_and_acceleration_and_arrives_on_time():
    clock = SimClock()
    head = SimHead(KIEL, clock)
    pan = head.by_name["pan"]
    cpd = pan.spec.counts_per_deg
    vmax, amax = KIEL.axes["pan"].speed_deg_s * cpd, KIEL.axes["pan"].accel_deg_s2 * cpd
    distance = 60.0 * cpd
    pan.jog_to(distance, 1)
    trace = _run(head, clock, 2.0)
    speeds = [v for _, _, v in trace]
    assert max(speeds) <= vmax * 1.0001
    accels = [abs(b - a) / 0.001 for a, b in itertools.pairwise(speeds)]
    last = max(i for i, v in enumerate(speeds) if v > 0)
    assert max(accels[:last - 1]) <= amax * 1.0001
    # the arrival step lands on the target: at most two steps' worth of deceleration
    assert max(accels) <= 2 * amax
    arrival = next(t for t, x, v in trace if x == distance and v == 0.0)
    expected = distance / vmax + vmax / amax       # trapezoid: cruise + one ramp's worth
    assert arrival == pytest.approx(expected, abs=0.01)
    assert pan.in_position


def test_short_move_is_triangular_and_never_overshoots():
    clock = SimClock()
    head = SimHead(KIEL, clock)
    pan = head.by_name["pan"]
    target = 1.0 * pan.spec.counts_per_deg
    pan.jog_to(target, 1)
    trace = _run(head, clock, 0.5)
    assert max(x for _, x, _ in trace) <= target
    assert trace[-1][1] == target
    peak = max(v for _, _, v in trace)
    amax = KIEL.axes["pan"].accel_deg_s2 * pan.spec.counts_per_deg
    assert peak == pytest.approx(math.sqrt(amax * target), rel=0.02)


def test_encoder_quantises_reported_position():
    clock = SimClock()
    head = SimHead(KIEL, clock)
    verg = head.by_name["left_vergence"]
    verg.jog_to(833.33, 3)
    _run(head, clock, 0.5)
    assert verg.reported_counts == 833.0


def test_settle_error_leaves_the_shaft_within_half_a_count_unseen():
    clock = SimClock()
    head = SimHead(KIEL, clock, settle_error_counts=0.5, seed=2)
    verg = head.by_name["left_vergence"]
    ends = []
    for target in (100.0, 250.0, 400.0, 550.0, 700.0):
        verg.jog_to(target, 3)
        _run(head, clock, 0.3)
        assert abs(verg.actual - target) <= 0.5 and verg.in_position
        assert verg.reported_counts == round(verg.actual)
        ends.append(verg.actual - target)
    assert len(set(ends)) == len(ends) and max(map(abs, ends)) > 0.05     # not all on target
    again = SimHead(KIEL, SimClock(), seed=2).by_name["left_vergence"]
    assert again.settle_error == 0.0                  # off unless asked for


def test_limit_switch_stops_the_axis_and_reports_it():
    clock = SimClock()
    head = SimHead(KIEL, clock)
    tilt = head.by_name["tilt"]
    tilt.jog_to(80.0 * tilt.spec.counts_per_deg, 2)   # switch sits 2 deg beyond the soft limit
    _run(head, clock, 3.0)
    assert tilt.positive_limit and not tilt.negative_limit
    assert tilt.status().positive_limit
    assert tilt.actual == pytest.approx(47.0 * tilt.spec.counts_per_deg)
    assert not tilt.moving


def test_homing_moves_to_the_switch_and_sets_the_reference():
    clock = SimClock()
    head = SimHead(KIEL, clock, power_on_deg={"pan": 5.0})
    pan = head.by_name["pan"]
    assert pan.reported_counts == 0.0 and not pan.homed          # encoder starts at zero
    pan.home(1)
    assert not pan.status().home_complete
    _run(head, clock, 1.0)
    assert pan.homed and pan.status().home_complete
    assert pan.actual == 0.0 and pan.reported_counts == 0.0
    pan.jog_to(1000, 1)
    _run(head, clock, 1.0)
    assert pan.actual == 1000.0


def test_home_while_moving_and_move_after_kill_are_refused():
    clock = SimClock()
    head = SimHead(KIEL, clock)
    pan = head.by_name["pan"]
    pan.jog_to(5000, 1)
    _run(head, clock, 0.05)
    with pytest.raises(SimCommandError) as err:
        pan.home(1)
    assert err.value.error == pmac.MOVE_NOT_FINISHED
    pan.kill()
    with pytest.raises(SimCommandError) as err:
        pan.jog_to(0, 1)
    assert err.value.error == pmac.OPEN_LOOP
    pan.jog_stop()                 # closes the loop again
    pan.jog_to(0, 1)


def test_stuck_axis_trips_on_following_error():
    clock = SimClock()
    head = SimHead(KIEL, clock)
    pan = head.by_name["pan"]
    pan.faults.stuck = True
    pan.jog_to(20 * pan.spec.counts_per_deg, 1)
    _run(head, clock, 1.0)
    assert pan.fatal_following_error and pan.open_loop and not pan.amp_enabled
    assert pan.actual == 0.0


def test_reset_loses_homing_and_stops():
    clock = SimClock()
    head = SimHead(KIEL, clock)
    for axis in head.axes.values():
        axis.home(axis.spec.motor)
    _run(head, clock, 0.1)
    assert all(a.homed for a in head.axes.values())
    head.by_name["pan"].jog_to(5000, 1)
    _run(head, clock, 0.2)
    head.reset()
    assert not any(a.homed for a in head.axes.values())
    position = head.by_name["pan"].actual
    _run(head, clock, 0.5)
    assert head.by_name["pan"].actual == position
    assert head.by_name["pan"].reported_counts == 0.0

