"""Triangulation (eq. 9), the cyclopean angle, the Kiel head's theoretical error, the map."""

from __future__ import annotations

import math

import pytest

from headd.depth import (
    DepthMap,
    fixation_direction,
    symmetric_angles,
    symmetric_depth,
    triangulate,
    vergence_relative_error,
)


def test_symmetric_fixation_by_hand():
    # B = 250 mm, each camera turned in by atan(125 / 2000): the point 2 m straight ahead.
    a = math.degrees(math.atan(125 / 2000))
    fix = triangulate(a, a, 250.0)
    assert fix.z_mm == pytest.approx(2000.0) and fix.gamma_deg == pytest.approx(0.0, abs=1e-12)
    assert symmetric_depth(2 * a, 250.0) == pytest.approx(2000.0)


def test_asymmetric_fixation_by_hand():
    # The point (x, z) = (500, 1500): the left camera at x = -125 turns in by
    # atan(625 / 1500), the right one at x = +125 turns out (negative) by atan(375 / 1500).
    al = math.degrees(math.atan(625 / 1500))
    ar = -math.degrees(math.atan(375 / 1500))
    fix = triangulate(al, ar, 250.0)
    assert fix.z_mm == pytest.approx(math.hypot(500, 1500))
    assert fix.gamma_deg == pytest.approx(math.degrees(math.atan2(500, 1500)))


def test_axes_that_do_not_meet():
    assert triangulate(0.0, 0.0, 250.0) is None
    assert triangulate(-3.0, 1.0, 250.0) is None


def test_kiel_theoretical_error_matches_the_paper():
    """Hansen & Sommer §5.2: 0.006 deg on each vergence axis, B = 250 mm: about 0.09 % at 1 m
    and 0.9 % at 10 m."""
    assert 100 * vergence_relative_error(1000.0, 250.0, 0.006) == pytest.approx(0.09, abs=0.01)
    assert 100 * vergence_relative_error(10000.0, 250.0, 0.006) == pytest.approx(0.9, abs=0.1)


def test_fixation_direction_follows_pan_and_tilt():
    a = symmetric_angles(3000.0, 250.0)
    fix = triangulate(a, a, 250.0)
    assert fixation_direction(fix, 20.0, 0.0) == pytest.approx((20.0, 0.0))
    assert fixation_direction(fix, 0.0, 15.0) == pytest.approx((0.0, 15.0))


def test_depth_map_cells_at_one_degree():
    m = DepthMap()
    m.add(10.2, 0.3, 3000.0)
    m.add(9.8, -0.2, 3100.0)
    m.add(-20.0, 5.0, 5000.0)
    assert len(m) == 2 and m.depth(10.0, 0.0) == pytest.approx(3050.0)
    assert m.measured_near(10.6, 0.0) and not m.measured_near(12.5, 0.0)
    assert m.points()[0] == (10.0, 0.0, 3050.0)
    with pytest.raises(ValueError):
        m.add(0.0, 0.0, float("nan"))
