"""Camera poses from joint angles, projection, aiming the right camera."""

from __future__ import annotations

import math

import numpy as np
import pytest

from headd.drivers.kinematics import (
    aim_right_camera,
    camera_poses,
    direction_angles,
    direction_of,
    project,
)
from headd.drivers.model import HUMANOID, KIEL

ZERO = {"pan": 0.0, "tilt": 0.0, "left_vergence": 0.0, "right_vergence": 0.0}


def test_parallel_cameras_see_the_textbook_disparity():
    cam = KIEL.camera
    left, right = camera_poses(KIEL, ZERO)
    assert left.centre == pytest.approx([-125, 0, 0]) and right.centre == pytest.approx([125, 0, 0])
    point = np.array([0.0, 0.0, 2000.0])
    ul = project(left, point, cam.focal_px, cam.cx, cam.cy)[0]
    ur = project(right, point, cam.focal_px, cam.cx, cam.cy)[0]
    assert ul[0] - ur[0] == pytest.approx(250 * cam.focal_px / 2000)
    assert ul[1] == ur[1] == pytest.approx(cam.cy)


def test_image_axes_point_right_and_down():
    cam = KIEL.camera
    _, right = camera_poses(KIEL, ZERO)
    up = project(right, np.array([125.0, 100.0, 1000.0]), cam.focal_px, cam.cx, cam.cy)[0]
    to_the_right = project(right, np.array([225.0, 0.0, 1000.0]), cam.focal_px, cam.cx, cam.cy)[0]
    assert up[1] < cam.cy and to_the_right[0] > cam.cx


def test_positive_vergence_turns_inward_and_pan_turns_right():
    left, right = camera_poses(KIEL, dict(ZERO, left_vergence=10, right_vergence=10))
    assert left.axis[0] > 0 and right.axis[0] < 0
    _, right = camera_poses(KIEL, dict(ZERO, pan=30))
    assert direction_angles(right.axis)[0] == pytest.approx(30)
    _, right = camera_poses(KIEL, dict(ZERO, tilt=10))
    assert direction_angles(right.axis)[1] == pytest.approx(10)


def test_optical_centre_sits_in_front_of_the_rotation_centre():
    left, right = camera_poses(HUMANOID, dict(ZERO, right_vergence=20))
    offset = 18.75 + 5.4
    pivot = np.array([32.5, 0.0, 0.0])
    assert np.linalg.norm(right.centre - pivot) == pytest.approx(offset)
    assert right.centre - pivot == pytest.approx(offset * right.axis)


@pytest.mark.parametrize("model", [KIEL, HUMANOID])
@pytest.mark.parametrize("keep_pan", [True, False])
def test_aiming_puts_the_target_on_the_image_centre(model, keep_pan):
    cam = model.camera
    start = {"pan": 10.0, "tilt": -3.0, "left_vergence": 3.0, "right_vergence": 2.0}
    target = 1800.0 * direction_of(25.0, 6.0)
    joints = aim_right_camera(model, start, target, keep_pan=keep_pan)
    _, right = camera_poses(model, joints)
    assert project(right, target, cam.focal_px, cam.cx, cam.cy)[0] == pytest.approx(
        [cam.cx, cam.cy], abs=1e-6)
    if keep_pan:
        assert joints["pan"] == start["pan"]
    else:
        assert joints["right_vergence"] == start["right_vergence"]


def test_direction_round_trip():
    for az, el in [(0, 0), (-40, 10), (70, -20)]:
        assert direction_angles(direction_of(az, el)) == pytest.approx((az, el))
    assert math.isclose(np.linalg.norm(direction_of(12, 34)), 1.0)
