"""The one simulated rig (headd/simrig.py): what the experiments build their heads with."""

from __future__ import annotations

import numpy as np
import pytest

from headd.drivers.model import HUMANOID
from headd.sim.scene import build_scene, linear_unit_scene, rail_objects
from headd.simrig import SimRig


def test_show_changes_the_scene_under_the_same_head():
    with SimRig.build("plane", plane_distance_mm=2000.0) as rig:
        joints = rig.true_joints()
        before = rig.cameras.grab()
        assert rig.truth(joints) == pytest.approx(2000.0, rel=0.01)
        rig.show(build_scene("plane", seed=3, distance_mm=900.0))
        after = rig.cameras.grab()
        assert rig.truth(joints) == pytest.approx(900.0, rel=0.01)
        assert rig.true_joints() == joints                   # the head did not move
        assert after.sequence == before.sequence + 1          # nor the camera change
        assert not np.array_equal(after.left, before.left)


def test_colour_frames_of_a_coloured_scene():
    obj = rail_objects(0)[2]
    scene = linear_unit_scene(obj, 800.0, 0)
    with SimRig.build(scene, HUMANOID, colour=True) as rig:
        assert rig.cameras.grab().left.ndim == 3
        rig.show(build_scene("plane"))                         # a grey scene: grey frames
        assert rig.cameras.grab().left.ndim == 2
    with SimRig.build(scene, HUMANOID) as rig:
        assert rig.cameras.grab().left.ndim == 2


def settled_offsets(seed: int, settle_error_counts: float) -> list[float]:
    """Where the left axis came to rest after each of five moves, in counts off its
    target."""
    with SimRig.build("plane", HUMANOID, seed=seed,
                      settle_error_counts=settle_error_counts) as rig:
        spec = rig.model.axes["left_vergence"]
        offsets = []
        for deg in (3.0, 5.0, 2.0, 7.0, 4.0):
            rig.motion.move({"left_vergence": deg})
            rig.motion.wait_in_position(["left_vergence"])
            offsets.append((rig.true_joints()["left_vergence"] - deg) * spec.counts_per_deg)
        return offsets


def test_the_servo_settles_within_its_error_as_the_seed_draws_it():
    offsets = settled_offsets(7, 0.5)
    assert all(abs(o) <= 0.5 + 1e-9 for o in offsets)
    assert max(abs(o) for o in offsets) > 0.05                # the shaft is not on the count
    assert settled_offsets(7, 0.5) == offsets
    assert settled_offsets(8, 0.5) != offsets
    assert all(abs(o) < 1e-9 for o in settled_offsets(7, 0.0))


@pytest.mark.parametrize("unit", [0, 2])
def test_the_truth_at_a_pixel_is_the_distance_along_that_pixels_ray(unit):
    # A plane 2 m ahead: the right camera's pixel 120 px right of centre looks about
    # atan(120 / f) aside, where the plane is farther from the cyclopean point; on a unit
    # the ray bends through its lens, so only roughly.
    with SimRig.build("plane", plane_distance_mm=2000.0, unit=unit) as rig:
        joints, cam = rig.true_joints(), rig.model.camera
        centre = rig.truth(joints)
        aside = rig.cameras.truth(joints, pixel=(cam.cx + 120.0, cam.cy))
        assert rig.cameras.truth(joints, pixel=(cam.cx, cam.cy)) == centre
        angle = np.arctan(120.0 / cam.focal_px)
        expected = np.hypot(2000.0 * np.tan(angle) + rig.model.geometry.baseline_mm / 2,
                            2000.0)
        assert aside == pytest.approx(expected, rel=0.001 if unit == 0 else 0.03)
        assert aside > centre + 20.0
