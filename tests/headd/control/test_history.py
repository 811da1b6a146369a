"""The joint history a cycle's exposure time is matched against (headd/control/history.py)."""

from __future__ import annotations

import pytest

from headd.control.history import JointHistory


def test_an_angle_between_two_reads_is_interpolated_outside_them_held():
    h = JointHistory()
    h.add(1.0, {"pan": 0.0, "left_vergence": 2.0})
    h.add(2.0, {"left_vergence": 4.0})
    assert h.at(1.5) == {"pan": 0.0, "left_vergence": pytest.approx(3.0)}
    assert h.at(0.0)["left_vergence"] == 2.0 and h.at(9.0)["left_vergence"] == 4.0
    assert h.covers(2.0, ("left_vergence",)) and not h.covers(2.0, ("pan",))
    assert not h.covers(2.5, ("left_vergence",)) and not h.covers(0.0, ("tilt",))


def test_it_keeps_the_newest_reads_in_order():
    h = JointHistory(keep=3)
    for t in range(5):
        h.add(float(t), {"tilt": 10.0 * t})
    h.add(1.0, {"tilt": -1.0})                 # late: older than the newest, ignored
    assert h.at(0.0)["tilt"] == 20.0 and h.at(3.5)["tilt"] == pytest.approx(35.0)
    assert h.newest("tilt") == 4.0
