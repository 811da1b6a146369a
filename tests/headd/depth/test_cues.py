"""The three depth cues of Interaction Range on rendered views of the linear unit."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from headd.depth.cues import (
    _mean_disparity,
    familiar_size_depth,
    rectify,
    segment_hue,
    static_stereo_depth,
    stereo_disparity_depth,
    vergence_depth,
)
from headd.drivers.kinematics import camera_poses
from headd.drivers.model import HUMANOID
from headd.sim.render import Renderer
from headd.sim.scene import linear_unit_scene, rail_objects

OBJECT = rail_objects()[4]              # 94 mm wide


def views(platform_mm: float, verged: bool = True):
    scene = linear_unit_scene(OBJECT, platform_mm)
    true = platform_mm + OBJECT.placement_error_mm
    a = math.degrees(math.atan2(HUMANOID.geometry.baseline_mm / 2, true)) if verged else 0.0
    joints = {"pan": 0.0, "tilt": 0.0, "left_vergence": a, "right_vergence": a}
    renderer = Renderer(scene, HUMANOID.camera)
    left, right = (renderer.render(p) for p in camera_poses(HUMANOID, joints))
    return left, right, joints, true


def test_the_scene_is_in_colour_and_the_object_is_found():
    left, right, _, _ = views(600.0)
    assert left.shape == (300, 400, 3)
    mask = segment_hue(right, OBJECT.hue)
    ys, xs = np.nonzero(mask)
    assert abs(xs.mean() - 199.5) < 3 and abs(ys.mean() - 149.5) < 3     # fixated: centred


def test_segment_hue_keeps_the_largest_region_of_the_hue_round_the_circle():
    """OpenCV's hue runs 0..179 and wraps: hue 2 takes 178 as its own, not a desaturated
    patch of it nor a hue 10 away; of two regions the larger is the object."""
    hsv = np.zeros((60, 80, 3), np.uint8)
    hsv[..., 1:] = (200, 200)
    hsv[..., 0] = 90                                       # a far hue everywhere else
    hsv[5:25, 5:45, 0] = 178                               # the larger, across the wrap
    hsv[35:45, 5:15, 0] = 3                                # the smaller
    hsv[35:55, 40:75] = (2, 60, 200)                       # the hue, but grey
    hsv[48:58, 5:15, 0] = 12                               # 10 away
    mask = segment_hue(cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR), 2)
    expected = np.zeros(mask.shape, bool)
    expected[5:25, 5:45] = True
    assert np.array_equal(mask, expected)
    assert not segment_hue(np.full((20, 20, 3), 128, np.uint8), 2).any()


@pytest.mark.parametrize("platform", [320.0, 600.0, 1400.0])
def test_stereo_matches_the_objects_rows_as_over_the_whole_image(platform):
    """StereoBM on the object's rows (and what its blocks reach) gives the disparities of
    StereoBM over the whole image: the same mean, bit for bit, near and far, and for a
    mask at the image's bottom too."""
    left, right, _, _ = views(platform, verged=False)
    grey = [cv2.cvtColor(im, cv2.COLOR_BGR2GRAY) for im in (left, right)]
    object_mask = segment_hue(left, OBJECT.hue)
    bottom = np.zeros(object_mask.shape, bool)
    bottom[-20:, 150:250] = True
    for mask in (object_mask, bottom):
        bm = cv2.StereoBM_create(numDisparities=96, blockSize=9)
        d = bm.compute(*grey).astype(np.float32) / 16.0
        valid = mask & (d >= 0)
        whole = float(d[valid].mean()) if valid.sum() >= 5 else None
        assert _mean_disparity(*grey, mask, 0, 96) == whole


@pytest.mark.parametrize("platform", [400.0, 700.0])
def test_each_cue_measures_the_object(platform):
    left, right, joints, true = views(platform)
    assert vergence_depth(joints, HUMANOID).z_mm == pytest.approx(true, rel=1e-6)
    assert familiar_size_depth(right, OBJECT.hue, OBJECT.width_mm, HUMANOID).z_mm == \
        pytest.approx(true, rel=0.05)
    assert stereo_disparity_depth(left, right, OBJECT.hue, HUMANOID, joints).z_mm == \
        pytest.approx(true, rel=0.02)
    left0, right0, _, _ = views(platform, verged=False)
    assert static_stereo_depth(left0, right0, OBJECT.hue, HUMANOID).z_mm == \
        pytest.approx(true, rel=0.03)


def test_rectified_baseline_is_shorter_than_b_when_verged():
    left, right, joints, _ = views(500.0)
    _, _, baseline, offset = rectify(left, right, HUMANOID, joints)
    a = math.radians(joints["left_vergence"])
    assert baseline == pytest.approx(65.0 - 2 * (18.75 + 5.4) * math.sin(a), abs=1e-6)
    assert offset == pytest.approx((18.75 + 5.4) * math.cos(a), abs=1e-6)


def test_a_calibrated_heads_uncertainty_widens_the_depth_sigma():
    from dataclasses import replace

    from headd.depth.cues import calibration_sigma_mm, fixation_cues
    from headd.drivers.model import KIEL, GeometryUncertainty

    assert calibration_sigma_mm(5000.0, KIEL) == 0.0           # a preset is exact
    known = replace(KIEL, uncertainty=GeometryUncertainty(0.03, (0.0035, 0.0035)))
    # dZ = Z^2/B d(sum of angles): 5 m, 250 mm, 0.0035 deg on each zero -> 8.6 mm, and
    # the baseline's 0.03 mm -> 0.6 mm beside it.
    expected = math.hypot(5000.0 ** 2 / 250.0 * math.radians(0.0035) * math.sqrt(2),
                          5000.0 * 0.03 / 250.0)
    assert calibration_sigma_mm(5000.0, known) == pytest.approx(expected)
    assert 8.0 < expected < 9.5
    # At a fixation 5 m ahead the vergence cue's sigma is the quantisation's and the
    # calibration's together.
    angle = math.degrees(math.atan2(125.0, 5000.0))
    joints = {"pan": 0.0, "tilt": 0.0, "left_vergence": angle, "right_vergence": angle}
    blank = np.full((KIEL.camera.height, KIEL.camera.width), 128, np.uint8)
    plain, _ = fixation_cues(blank, blank, KIEL, joints)
    wider, _ = fixation_cues(blank, blank, known, joints)
    quantisation = plain["vergence"]["sigma_mm"]
    assert wider["vergence"]["sigma_mm"] == pytest.approx(
        math.hypot(quantisation, calibration_sigma_mm(plain["vergence"]["z_mm"], known)),
        abs=0.01)
