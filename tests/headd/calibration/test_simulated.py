"""``headd calibrate cameras --unit 0``: the ideal simulated head, calibrated through its
cameras, is the head model's nominal pinhole camera; the file and camera_info written
read back."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import yaml

from headd.calibration.board import Board
from headd.calibration.file import read_calibration
from headd.calibration.simulated import FIT_MARGIN_PX, NO_AIM, board_poses
from headd.drivers.kinematics import camera_poses, project
from headd.drivers.model import AXIS_NAMES, HUMANOID, KIEL
from headd.sim.scene import Chessboard
from tests.conftest import headd


def largest_displacement_px(K: np.ndarray, dist: np.ndarray, size: tuple[int, int]) -> float:
    """How far ``dist`` moves any pixel of the image (against no distortion), in pixels."""
    w, h = size
    grid = np.stack(np.meshgrid(np.linspace(0, w - 1, 33), np.linspace(0, h - 1, 31)),
                    axis=-1).reshape(-1, 1, 2).astype(np.float64)
    undistorted = cv2.undistortPoints(grid, K, dist, P=K)
    return float(np.linalg.norm(undistorted - grid, axis=2).max())


@pytest.fixture(scope="module")
def unit0(tmp_path_factory):
    folder = tmp_path_factory.mktemp("unit0")
    out, info = folder / "cal.toml", folder / "info"
    result = headd("calibrate", "cameras", "--unit", "0", "--out", str(out),
                   "--camera-info", str(info), "--json", timeout=120)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout), out, info, result.stderr


def test_the_ideal_head_calibrates_to_the_nominal_camera(unit0):
    summary, _, _, stderr = unit0
    cam = KIEL.camera
    for side in ("left", "right"):
        fit = summary[side]
        assert fit["fx"] == pytest.approx(cam.focal_px, rel=0.005)
        assert fit["fy"] == pytest.approx(cam.focal_px, rel=0.005)
        assert abs(fit["cx"] - cam.cx) < 1.5 and abs(fit["cy"] - cam.cy) < 1.5
        K = np.array([[fit["fx"], 0, fit["cx"]], [0, fit["fy"], fit["cy"]], [0, 0, 1]])
        assert largest_displacement_px(K, np.array(fit["dist"]), (cam.width, cam.height)) < 0.5
        assert fit["rms_px"] < 0.1
    stereo = summary["stereo"]
    assert stereo["baseline_mm"] == pytest.approx(KIEL.geometry.baseline_mm, abs=1.0)
    assert max(abs(a) for a in stereo["rotation_deg"]) < 0.1
    assert stereo["rms_px"] < 0.1
    assert summary["views"] >= 40
    assert "simulated unit 0" in stderr


def test_the_file_reads_back_as_written(unit0):
    summary, out, _, _ = unit0
    cal = read_calibration(out)
    assert cal.head == "sim" and cal.model == "kiel" and cal.image_size == (512, 480)
    assert cal.left.K[0, 0] == summary["left"]["fx"]
    assert list(cal.right.dist) == summary["right"]["dist"]
    assert cal.stereo.baseline_mm == pytest.approx(summary["stereo"]["baseline_mm"])
    assert cal.board.columns == 9 and cal.board.rows == 6 and cal.views == summary["views"]
    assert cal.date.startswith("20")


def test_camera_info_is_the_ros_layout(unit0):
    summary, _, info, _ = unit0
    for side in ("left", "right"):
        data = yaml.safe_load((info / f"{side}.yaml").read_text())
        assert set(data) == {"image_width", "image_height", "camera_name", "camera_matrix",
                             "distortion_model", "distortion_coefficients",
                             "rectification_matrix", "projection_matrix"}
        assert (data["image_width"], data["image_height"]) == (512, 480)
        assert data["camera_name"] == f"sim_{side}"
        assert data["distortion_model"] == "plumb_bob"
        for key, shape in (("camera_matrix", (3, 3)), ("distortion_coefficients", (1, 5)),
                           ("rectification_matrix", (3, 3)), ("projection_matrix", (3, 4))):
            m = data[key]
            assert (m["rows"], m["cols"]) == shape and len(m["data"]) == shape[0] * shape[1]
        K = np.array(data["camera_matrix"]["data"]).reshape(3, 3)
        assert K[0, 0] == pytest.approx(summary[side]["fx"], rel=1e-6)
        assert K[1, 2] == pytest.approx(summary[side]["cy"], rel=1e-6)
        assert data["distortion_coefficients"]["data"] == pytest.approx(summary[side]["dist"],
                                                                         rel=1e-6, abs=1e-12)
        R = np.array(data["rectification_matrix"]["data"]).reshape(3, 3)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-6)
    right = yaml.safe_load((info / "right.yaml").read_text())["projection_matrix"]["data"]
    # Tx = -fx' * baseline: the right camera's P carries the baseline (in the board's mm).
    assert -right[3] / right[0] == pytest.approx(summary["stereo"]["baseline_mm"], rel=1e-3)


def test_no_such_unit(tmp_path):
    out = tmp_path / "cal.toml"
    result = headd("calibrate", "cameras", "--unit", "-1", "--out", str(out))
    assert result.returncode == 2 and not out.exists()
    assert "argument --unit: -1: allowed is 0-1000000 (0: the ideal head)" in result.stderr


# An aim as a unit shows it (measure_aim: its zeros, mounting and principal points move
# the straight-on board by tens of pixels; unit 1's right camera, 45 of 56 views before).
UNIT_AIM = {"left": (24.0, -17.0), "right": (-31.0, 22.0)}


@pytest.mark.parametrize("aim", [NO_AIM, UNIT_AIM], ids=["nominal", "aimed-off"])
@pytest.mark.parametrize("model", [KIEL, HUMANOID], ids=["kiel", "humanoid"])
def test_every_scripted_view_fits_its_image(model, aim):
    """All 216 single views and 8 pairs are kept on both heads, each single view's board
    inside its image as the nominal model projects it moved by the aim, with the margin
    the script keeps: the humanoid head's wide lens needs its near tilted views moved
    farther (without that it kept 148 single views)."""
    board = Board(9, 6, 25.0)
    poses = board_poses(board, model, aim)
    assert len(poses) == 224
    cam = model.camera
    home = dict(zip(("left", "right"),
                    camera_poses(model, dict.fromkeys(AXIS_NAMES, 0.0)), strict=True))
    target = Chessboard(board.columns, board.rows, board.square_mm)
    edge = np.array([cam.width - 1, cam.height - 1])
    for name, centre, rotation in poses:
        pair = name.startswith("both")
        for side in ("left", "right") if pair else (name[:-4],):
            uv = project(home[side], target.corners(centre, rotation), cam.focal_px,
                         cam.cx, cam.cy)
            if pair:                       # not aimed: whole in both images, nominally
                assert (uv.min(axis=0) > 0).all() and (uv.max(axis=0) < edge).all(), (name, side)
                continue
            uv = uv + aim[side]
            assert (uv.min(axis=0) > FIT_MARGIN_PX).all() and \
                (uv.max(axis=0) < edge - FIT_MARGIN_PX).all(), (name, side)


def test_the_file_records_the_cameras_it_was_made_on(unit0):
    summary, out, _, stderr = unit0
    assert read_calibration(out).cameras == "simulated unit 0"
    assert summary["cameras"] == "simulated unit 0"
    assert summary["verdict"] == {"good": True, "redo": []}
    assert stderr.strip().splitlines()[-1] == "headd calibrate: good"


@pytest.mark.parametrize("command", ["head", "check"])
def test_another_units_cameras_are_refused_naming_both_units(unit0, command):
    # The README's sequence once calibrated the cameras on unit 0 and the head on unit 1,
    # and the head's fit failed ("did not converge (residual 0.51 px)") without saying why.
    _, out, _, _ = unit0
    result = headd("calibrate", command, "--unit", "1", "--calibration", str(out), timeout=60)
    assert result.returncode == 2 and result.stdout == "", result.stderr
    line, = result.stderr.strip().splitlines()
    assert line == (f"headd calibrate {command}: calibration file {out} was made on the "
                    "cameras of simulated unit 0, this head's are those of simulated unit 1: "
                    "calibrate these cameras first (headd calibrate cameras)")


def test_a_file_that_does_not_record_its_cameras_is_taken_to_be_of_these(unit0, tmp_path):
    # Files from before the record still load; the command says what it assumes.
    from headd.calibration.file import check_cameras

    _, out, _, _ = unit0
    old = tmp_path / "old.toml"
    old.write_text("".join(line for line in out.read_text().splitlines(keepends=True)
                           if not line.startswith("cameras = ")))
    cal = read_calibration(old)
    assert cal.cameras == ""
    note = check_cameras(cal, str(old), "simulated unit 1")
    assert note == (f"calibration file {old} does not record the cameras it was made on "
                    "(saved images, or written before headd recorded them): taken to be of "
                    "simulated unit 1")
    assert check_cameras(read_calibration(out), str(out), "simulated unit 0") is None
