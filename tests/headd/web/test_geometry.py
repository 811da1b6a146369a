"""A clicked pixel's direction (headd web): what the daemon's saccade turns the right
camera's optical axis onto, from the joints of the image clicked."""

from __future__ import annotations

import pytest

from headd.control import saccade
from headd.drivers.kinematics import camera_poses, direction_angles, direction_of
from headd.drivers.model import KIEL
from headd.web.geometry import ImageGeometry, PixelError

JOINTS = {"pan": 12.0, "tilt": -4.0, "left_vergence": 3.0, "right_vergence": 1.5}


def test_the_centre_pixel_is_the_right_cameras_axis():
    geometry = ImageGeometry(KIEL)
    cam = KIEL.camera
    _, right = camera_poses(KIEL, JOINTS)
    assert geometry.direction(cam.cx, cam.cy, JOINTS) == pytest.approx(
        direction_angles(right.axis), abs=1e-9)


@pytest.mark.parametrize("u,v", [(40.0, 400.0), (470.0, 30.0), (300.5, 200.25)])
def test_a_saccade_to_a_pixels_direction_turns_the_right_axis_onto_it(u, v):
    az, el = ImageGeometry(KIEL).direction(u, v, JOINTS)
    plan = saccade(KIEL, JOINTS, direction_of(az, el))
    assert plan is not None
    _, right = camera_poses(KIEL, plan)
    assert direction_angles(right.axis) == pytest.approx((az, el), abs=1e-3)


def test_with_zero_offsets_the_readings_are_made_true_angles_first():
    offsets = {"pan": 1.5, "tilt": -0.5, "left_vergence": 0.25, "right_vergence": -0.75}
    readings = {n: JOINTS[n] + offsets[n] for n in JOINTS}
    assert ImageGeometry(KIEL, offsets).direction(100.0, 50.0, readings) == pytest.approx(
        ImageGeometry(KIEL).direction(100.0, 50.0, JOINTS), abs=1e-9)


def test_a_pixel_outside_the_image_or_joints_missing_are_refused():
    geometry = ImageGeometry(KIEL)
    with pytest.raises(PixelError, match=r"outside the 512x480 image"):
        geometry.direction(600.0, 10.0, JOINTS)
    with pytest.raises(PixelError, match=r"lack left_vergence"):
        geometry.direction(10.0, 10.0, {k: v for k, v in JOINTS.items()
                                        if k != "left_vergence"})


def test_a_unisights_pixel_is_aimed_at_by_pan_and_tilt_alone():
    """A UniSight's one camera: its pixels' directions from pan and tilt alone (the
    vergences it has not fixed at 0), and its fixate (pan, tilt to the direction) puts
    the camera's axis on that direction."""
    unisight = KIEL.with_axes({n: KIEL.axes[n] for n in ("pan", "tilt")})
    geometry, cam = ImageGeometry(unisight), KIEL.camera
    # The four-axis head's right camera with its vergences at 0 is where the UniSight's is.
    _, right = camera_poses(KIEL, {**JOINTS, "pan": 5.0, "tilt": 2.0, "left_vergence": 0.0,
                                   "right_vergence": 0.0})
    az, el = geometry.direction(100.0, 300.0, {"pan": 5.0, "tilt": 2.0})
    assert (az, el) == pytest.approx(direction_angles(right.ray(100.0, 300.0, cam.focal_px,
                                                                cam.cx, cam.cy)), abs=1e-9)
    assert abs(az - 5.0) > 2.0 and abs(el - 2.0) > 2.0     # off the centre: not the axis
    # Its fixate (pan, tilt to the direction) puts the camera's axis on it.
    _, aimed = camera_poses(unisight, {"pan": az, "tilt": el})
    assert direction_angles(aimed.axis) == pytest.approx((az, el), abs=1e-9)
    with pytest.raises(PixelError, match=r"lack tilt"):
        geometry.direction(10.0, 10.0, {"pan": 5.0})
