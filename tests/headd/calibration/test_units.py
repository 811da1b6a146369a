"""``headd calibrate cameras --unit N`` on three imperfect units, scored against ``headd sim
truth --unit N`` (the only door to a unit's truth): fx and fy within 0.5 %, cx and cy
within 1.5 px, and a distortion whose displacement of the image's pixels differs from
the true one by under 0.5 px everywhere."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

UNITS = (1, 2, 3)


def displacement_field(camera: dict, size: tuple[int, int]) -> np.ndarray:
    """Where the lens moves each point of the ideal image of ``camera`` (px, (N, 2)), over
    a grid of points that covers the image: the distorted pixel minus the pinhole pixel of
    the same ray."""
    w, h = size
    K = np.array([[camera["fx"], 0, camera["cx"]], [0, camera["fy"], camera["cy"]], [0, 0, 1]])
    grid = np.stack(np.meshgrid(np.linspace(0, w - 1, 41), np.linspace(0, h - 1, 39)),
                    axis=-1).reshape(-1, 1, 2).astype(np.float64)
    rays = cv2.undistortPoints(grid, K, np.asarray(camera["dist"], float))  # normalised
    rays3 = cv2.convertPointsToHomogeneous(rays)
    pinhole = (rays.reshape(-1, 2) * [camera["fx"], camera["fy"]]) + [camera["cx"], camera["cy"]]
    distorted, _ = cv2.projectPoints(rays3, np.zeros(3), np.zeros(3), K,
                                     np.asarray(camera["dist"], float))
    return distorted.reshape(-1, 2) - pinhole


def largest_distortion_difference_px(estimate: dict, truth: dict,
                                     size: tuple[int, int]) -> float:
    """The largest difference over the image between the estimated and the true lens
    displacement, each at the same image position (px)."""
    return float(np.linalg.norm(displacement_field(estimate, size)
                                - displacement_field(truth, size), axis=1).max())


@pytest.fixture(scope="module", params=UNITS, ids=lambda n: f"unit{n}")
def calibrated_unit(request, camera_calibration):
    return camera_calibration(request.param)


@pytest.mark.parametrize("side", ["left", "right"])
def test_a_units_intrinsics_are_recovered(calibrated_unit, side):
    unit, summary, truth, out = calibrated_unit
    est, true = summary[side], truth[side]
    assert out.exists()
    assert est["fx"] == pytest.approx(true["fx"], rel=0.005), f"unit {unit} {side} fx"
    assert est["fy"] == pytest.approx(true["fy"], rel=0.005), f"unit {unit} {side} fy"
    assert abs(est["cx"] - true["cx"]) < 1.5, f"unit {unit} {side} cx"
    assert abs(est["cy"] - true["cy"]) < 1.5, f"unit {unit} {side} cy"
    size = tuple(truth["image_size_px"])
    worst = largest_distortion_difference_px(est, true, size)
    assert worst < 0.5, f"unit {unit} {side}: distortion off by up to {worst:.2f} px"
    assert 0 < est["rms_px"] < 0.2 and 0 < summary["stereo"]["rms_px"] < 0.2
    # The standard errors it reports are honest: the principal point is within 3.5 of them.
    std = est["std_errors_px"]
    assert 0 < std["cx"] < 1.0 and 0 < std["cy"] < 1.0
    assert abs(est["cx"] - true["cx"]) < 3.5 * std["cx"], f"unit {unit} {side} cx vs its std"
    assert abs(est["cy"] - true["cy"]) < 3.5 * std["cy"], f"unit {unit} {side} cy vs its std"


def test_the_scoring_sees_a_wrong_distortion(calibrated_unit):
    """The score is not blind: the same camera with k1 off by 0.01 differs by > 0.5 px."""
    _, _, truth, _ = calibrated_unit
    wrong = {**truth["left"], "dist": [truth["left"]["dist"][0] + 0.01,
                                       *truth["left"]["dist"][1:]]}
    size = tuple(truth["image_size_px"])
    assert largest_distortion_difference_px(wrong, truth["left"], size) > 0.5
