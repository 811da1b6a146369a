"""The joint history a cycle's exposure time is matched against (headd/control/history.py)."""

from __future__ import annotations

import math

import pytest

from headd.control.history import JointHistory, move_seconds
from headd.drivers.model import KIEL


def test_an_angle_between_two_reads_is_interpolated_outside_them_held():
    h = JointHistory()
    h.add(1.0, {"pan": 0.0, "left_vergence": 2.0})
    h.add(2.0, {"left_vergence": 4.0})
    assert h.at(1.5) == {"pan": 0.0, "left_vergence": pytest.approx(3.0)}
    assert h.at(0.0)["left_vergence"] == 2.0 and h.at(9.0)["left_vergence"] == 4.0
    assert h.covers(2.0, ("left_vergence",)) and not h.covers(2.0, ("pan",))
    assert not h.covers(2.5, ("left_vergence",)) and not h.covers(0.0, ("tilt",))


def test_it_keeps_the_newest_samples_in_time_order():
    h = JointHistory(keep=4)
    for t in range(5):
        h.add(float(t), {"tilt": 10.0 * t})
    assert h.at(0.0)["tilt"] == 10.0 and h.at(3.5)["tilt"] == pytest.approx(35.0)
    h.add(2.5, {"tilt": 0.0})                  # a read between two others goes between
    assert h.at(2.5)["tilt"] == 0.0 and h.newest("tilt") == 4.0


def test_a_commanded_move_arrives_when_the_axis_can_get_there():
    """A 0.1 deg move of a 300 deg/s, 3000 deg/s^2 axis: a triangle of 2 sqrt(0.1/3000) s
    = 11.5 ms; the angle is on that ramp, not spread evenly until the next read."""
    axis = KIEL.axes["left_vergence"]
    assert move_seconds(axis, 0.1) == pytest.approx(2 * math.sqrt(0.1 / 3000))
    assert move_seconds(axis, 60.0) == pytest.approx(60 / 300 + 300 / 3000)
    h = JointHistory()
    h.add(0.0, {"left_vergence": 2.0})
    h.add_move(0.010, axis, 2.1)
    h.add(0.040, {"left_vergence": 2.1})
    arrive = 0.010 + move_seconds(axis, 0.1)
    assert h.at(0.010)["left_vergence"] == pytest.approx(2.0)
    assert h.at(0.5 * (0.010 + arrive))["left_vergence"] == pytest.approx(2.05)
    assert h.at(arrive)["left_vergence"] == pytest.approx(2.1)
    assert h.at(0.030)["left_vergence"] == pytest.approx(2.1)
    assert h.newest("left_vergence") == 0.040          # a move is no read
    h.add_move(0.050, axis, 2.0)
    assert not h.covers(0.051, ("left_vergence",))
