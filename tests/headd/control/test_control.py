"""Vergence law, level switching, gaze candidates and saccade plans."""

from __future__ import annotations

import math

import numpy as np
import pytest

from headd.control import (
    FAST,
    PAPER,
    VergenceController,
    local_maxima,
    measurable_px,
    saccade,
    visiting_order,
    within_limits,
)
from headd.control.gaze import move_time_s, ray_distance, view_surface
from headd.drivers.kinematics import camera_poses, direction_of, project
from headd.drivers.model import HUMANOID, KIEL


def test_pd_law_of_eq_8():
    vc = VergenceController(PAPER, 700.0, coarsest_level=4)
    first = vc.step(70.0)
    e1 = math.degrees(math.atan2(70.0, 700.0))
    assert first.delta_deg == pytest.approx(0.3 * e1)
    second = vc.step(35.0)
    e2 = math.degrees(math.atan2(35.0, 700.0))
    assert second.delta_deg == pytest.approx(0.3 * e2 + 0.05 * (e2 - e1))


def test_levels_go_finer_one_at_a_time_and_convergence_needs_the_finest():
    vc = VergenceController(FAST, 700.0, coarsest_level=4, converge_px=0.25)
    seen = []
    for dc in (0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1):
        step = vc.step(dc)
        seen.append((step.level, step.converged))
    assert [lv for lv, _ in seen] == [4, 3, 2, 1, 0, 0, 0]
    assert [c for _, c in seen] == [False] * 5 + [True, True]


def test_told_the_finest_level_is_blind_it_converges_one_coarser_and_stays():
    vc = VergenceController(FAST, 700.0, coarsest_level=4, converge_px=0.25)
    assert [vc.step(0.1).level for _ in range(3)] == [4, 3, 2]
    vc.converge_at(1)
    seen = [vc.step(0.1, 1) for _ in range(3)]
    assert [(s.level, s.next_level, s.converged) for s in seen] == \
        [(1, 1, False), (1, 1, True), (1, 1, True)]
    vc.reset()
    assert vc.converging_level == 0
    with pytest.raises(ValueError, match="level 5 outside 0..4"):
        vc.converge_at(5)


def test_no_level_switch_while_the_disparity_is_large():
    vc = VergenceController(FAST, 700.0, coarsest_level=4)
    big = 0.5 * measurable_px(3) + 1
    assert vc.step(big).next_level == 4
    assert vc.step(0.5 * measurable_px(3) - 1).next_level == 3


def test_nothing_measured_holds_still():
    vc = VergenceController(FAST, 700.0, coarsest_level=4)
    step = vc.step(None)
    assert step.delta_deg == 0.0 and not step.converged and step.next_level == 4


def test_local_maxima_upper_left_to_lower_right():
    energy = np.zeros((20, 20), np.float32)
    energy[15, 3] = 5.0
    energy[4, 12] = 4.0
    energy[4, 2] = 3.0
    peaks = local_maxima(energy, energy > 0)
    assert [(r, c) for r, c, _ in peaks] == [(4, 2), (4, 12), (15, 3)]
    assert local_maxima(energy, energy > 0, rows=(10, 20))[0][:2] == (15, 3)


def test_saccade_stays_inside_the_soft_limits():
    start = {"pan": 0.0, "tilt": 0.0, "left_vergence": 2.0, "right_vergence": 2.0}
    near = saccade(KIEL, start, direction_of(-10.0, 2.0))
    assert near is not None and within_limits(KIEL, near) and near["pan"] == 0.0
    # Far to the side: the vergence axes cannot, so pan takes over.
    far = saccade(KIEL, start, direction_of(70.0, 0.0))
    assert far is not None and within_limits(KIEL, far) and far["pan"] > 30.0
    # Beyond every limit: no plan at all (never a command outside the soft limits).
    assert saccade(KIEL, start, direction_of(0.0, 80.0)) is None
    assert saccade(KIEL, start, direction_of(179.0, 0.0)) is None


@pytest.mark.parametrize("model", [KIEL, HUMANOID])
def test_a_verged_saccade_puts_the_point_on_both_optical_axes(model):
    """Issue 33: the distance known, one move turns the right camera onto the point and
    the left one onto it too (the humanoid head's optical centres sit in front of its
    rotation centres); without it the vergence angle stays."""
    start = {"pan": 0.0, "tilt": 0.0, "left_vergence": 2.0, "right_vergence": 2.0}
    direction = direction_of(-8.0, 3.0)
    right_centre = camera_poses(model, start)[1].centre
    point = right_centre + 1500.0 * direction
    plan = saccade(model, start, direction, 1500.0)
    assert plan is not None and within_limits(model, plan)
    cam = model.camera
    for pose in camera_poses(model, plan):
        u, v = project(pose, point, cam.focal_px, cam.cx, cam.cy)[0]
        assert (u, v) == pytest.approx((cam.cx, cam.cy), abs=0.02)
    kept = saccade(model, start, direction)
    assert kept["left_vergence"] + kept["right_vergence"] == pytest.approx(4.0)


def test_ray_distance_is_where_the_two_pixels_rays_meet():
    joints = {"pan": 5.0, "tilt": -2.0, "left_vergence": 3.0, "right_vergence": 1.0}
    left, right = camera_poses(KIEL, joints)
    point = np.array([300.0, -150.0, 2500.0])
    cam = KIEL.camera
    (ul, vl), = project(left, point, cam.focal_px, cam.cx, cam.cy)
    (ur, vr), = project(right, point, cam.focal_px, cam.cx, cam.cy)
    distance = ray_distance(left, right, (ur, vr), (ul, vl), cam.focal_px, cam.cx, cam.cy)
    assert distance == pytest.approx(np.linalg.norm(point - right.centre), rel=1e-6)
    # Rays that diverge (the left one turned outward by ~16 deg): no distance.
    assert ray_distance(left, right, (ur, vr), (ul - 200.0, vl), cam.focal_px, cam.cx,
                        cam.cy) is None


def test_the_visiting_order_sweeps_instead_of_zigzagging():
    """Issue 33: candidates listed upper left to lower right (two rows) are visited each
    once, as a sweep along one row and back along the other (the shortest path here),
    not row by row with a jump back across the view between them."""
    start = {"pan": 0.0, "tilt": 0.0, "left_vergence": 2.0, "right_vergence": 2.0}
    across = (-20.0, -12.0, -4.0, 4.0, 12.0, 20.0)
    plans = [{"pan": 0.0, "tilt": tilt, "left_vergence": 2.0 + a, "right_vergence": 2.0 - a}
             for tilt in (0.8, -0.8) for a in across]

    def total(order):
        path = [start] + [plans[i] for i in order]
        return sum(move_time_s(KIEL, a, b) for a, b in zip(path, path[1:], strict=False))

    n = len(across)
    sweeps = [[*range(n // 2 - 1, -1, -1), *range(n, 2 * n), *range(n - 1, n // 2 - 1, -1)],
              [*range(n // 2, n), *range(2 * n - 1, n - 1, -1), *range(n // 2)]]
    order = visiting_order(KIEL, start, plans)
    assert sorted(order) == list(range(2 * n))
    assert total(order) <= min(total(s) for s in sweeps) + 1e-9
    assert total(order) < total(range(2 * n)) - 0.1      # the jump back: 0.23 s
    assert visiting_order(KIEL, start, []) == [] and visiting_order(KIEL, start, plans[:1]) == [0]


def test_the_view_surface_is_the_plane_at_the_candidates_match():
    """Issue 33: a map on the left image's grid (a slanted plane, 20 px of disparity, and
    a step of 6 px beyond column 300): the right image's pixel is looked up where its
    match lies, x - d(x) = u; on the plane the fit gives its disparity there with no
    spread, across the step a spread no fixation's check would pass; a blank map, none."""
    rows, cols = np.mgrid[0:240, 0:400].astype(np.float32)
    plane = 20.0 + 0.01 * cols + 0.02 * (rows - 120)
    valid = np.ones(plane.shape, bool)
    u, v = 150.0, 120.0
    found = view_surface(plane, valid, u, v, 24)
    x = u + found.disparity_px                 # the match, in the left image
    assert found.disparity_px == pytest.approx(20.0 + 0.01 * x, abs=0.02)
    assert found.spread_px < 0.05
    stepped = np.where(cols > 300, plane - 6.0, plane)
    assert view_surface(stepped, valid, 282.0, v, 24).spread_px > 1.0
    assert view_surface(plane, np.zeros_like(valid), u, v, 24) is None
    assert view_surface(plane, valid, u, 500.0, 24) is None          # outside the image
