"""The calibrated camera: frames remapped to the head model's nominal pinhole camera, and
the calibration file checked against the head before anything runs."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time

import cv2
import numpy as np
import pytest

from headd.backends import check_assembly, make_cameras, make_motion
from headd.calibration.board import Board
from headd.calibration.camera import (
    CalibratedStereoCamera,
    nominal_matrix,
    uncalibrated_note,
)
from headd.calibration.file import write_calibration
from headd.calibration.solve import Calibration, CameraFit, StereoFit
from headd.config import ConfigError, default_config, parse_config, with_calibration
from headd.drivers.interface import StereoCamera, StereoFrame
from headd.drivers.model import KIEL
from tests.conftest import ROOT, free_port, headd, until_serving

CAM = KIEL.camera
# A camera unlike the nominal one: focal lengths 2 % apart, the principal point 12 px
# off, a barrel lens.
TRUE_K = np.array([[690.0, 0, 268.0], [0, 704.0, 231.0], [0, 0, 1]])
TRUE_DIST = np.array([-0.28, 0.09, 0.0012, -0.0008, 0.0])


def calibration(K=TRUE_K, dist=TRUE_DIST, head="sim", model="kiel",
                size=(CAM.width, CAM.height)) -> Calibration:
    fit = CameraFit(K, dist, 0.1, 10)
    return Calibration(size, Board(9, 6, 25.0), fit, fit,
                       StereoFit(np.eye(3), np.array([-250.0, 0, 0]), 0.1, 10), 10,
                       head=head, model=model, date="2026-12-15T12:00:00+00:00")


def grid_points() -> np.ndarray:
    """Directions (normalised image coordinates) over the whole nominal image."""
    u, v = np.meshgrid(np.linspace(40, CAM.width - 41, 7), np.linspace(40, CAM.height - 41, 6))
    f = CAM.focal_px
    return np.stack([(u.ravel() - CAM.cx) / f, (v.ravel() - CAM.cy) / f], axis=1)


def dots(positions: np.ndarray) -> np.ndarray:
    """A dark image with a small bright Gaussian dot at each (sub-pixel) position."""
    y, x = np.mgrid[0:CAM.height, 0:CAM.width].astype(np.float32)
    image = np.zeros((CAM.height, CAM.width), np.float32)
    for px, py in positions:
        image += 250 * np.exp(-((x - px) ** 2 + (y - py) ** 2) / (2 * 1.5 ** 2))
    return np.clip(image, 0, 255).astype(np.uint8)


def centroids(image: np.ndarray, near: np.ndarray, radius: int = 6) -> np.ndarray:
    out = []
    for px, py in near:
        x0, y0 = int(round(px)) - radius, int(round(py)) - radius
        patch = image[y0:y0 + 2 * radius + 1, x0:x0 + 2 * radius + 1].astype(float)
        patch = np.clip(patch - 20, 0, None)
        yy, xx = np.mgrid[0:patch.shape[0], 0:patch.shape[1]]
        out.append((x0 + (patch * xx).sum() / patch.sum(), y0 + (patch * yy).sum() / patch.sum()))
    return np.array(out)


class FixedCamera(StereoCamera):
    """A stereo camera that gives the same pair at every grab."""

    backend_name = "fixed"

    def __init__(self, left: np.ndarray, right: np.ndarray) -> None:
        self.left, self.right, self.opened = left, right, False

    def open(self) -> None:
        self.opened = True

    def grab(self) -> StereoFrame:
        return StereoFrame(self.left, self.right, 1.0, 1.0, 1)

    def close(self) -> None:
        self.opened = False


def test_a_remapped_frame_shows_each_point_at_its_nominal_projection():
    rays = grid_points()
    points = np.concatenate([rays, np.ones((len(rays), 1))], axis=1)
    # Where the real camera images each direction, and where the nominal one would.
    raw_uv = cv2.projectPoints(points, np.zeros(3), np.zeros(3), TRUE_K, TRUE_DIST)[0][:, 0]
    nominal_uv = (nominal_matrix(CAM) @ points.T).T[:, :2]
    raw = dots(raw_uv)
    camera = CalibratedStereoCamera(FixedCamera(raw, raw), calibration(), CAM)
    camera.open()
    frame = camera.grab()
    assert frame.left.shape == raw.shape and frame.left.dtype == np.uint8
    for image in (frame.left, frame.right):
        error = np.linalg.norm(centroids(image, nominal_uv) - nominal_uv, axis=1)
        assert error.max() < 0.15, error.max()
    # Unremapped, the same points are pixels away from there (up to ~20 px at the corners).
    assert np.linalg.norm(raw_uv - nominal_uv, axis=1).max() > 10
    assert camera.raw.opened                 # the raw camera's own lifecycle
    camera.close()
    assert not camera.raw.opened


def test_the_nominal_calibration_leaves_the_frame_as_it_is():
    raw = dots(np.array([[100.3, 200.7], [400.5, 50.2]]))
    camera = CalibratedStereoCamera(FixedCamera(raw, raw),
                                    calibration(nominal_matrix(CAM), np.zeros(5)), CAM)
    frame = camera.grab()
    assert np.abs(frame.left.astype(int) - raw).max() <= 1


def test_a_nominal_pixel_is_traced_to_the_raw_pixel_the_remap_samples():
    raw = dots(np.array([[100.0, 100.0]]))
    camera = CalibratedStereoCamera(FixedCamera(raw, raw), calibration(), CAM)
    for x, y in ((CAM.cx, CAM.cy), (20.0, 30.0), (CAM.width - 15.0, CAM.height - 25.0)):
        ray = np.array([[(x - CAM.cx) / CAM.focal_px, (y - CAM.cy) / CAM.focal_px, 1.0]])
        expected = cv2.projectPoints(ray, np.zeros(3), np.zeros(3), TRUE_K, TRUE_DIST)[0][0, 0]
        assert camera.raw_pixel(0, x, y) == pytest.approx(tuple(expected), abs=1e-6)
        # The same as the remap's own table, sampled there.
        map_x, map_y = camera._tables[1]
        sample = cv2.remap(np.stack([map_x, map_y], axis=2), np.array([[x]], np.float32),
                           np.array([[y]], np.float32), cv2.INTER_LINEAR)[0, 0]
        assert camera.raw_pixel(1, x, y) == pytest.approx(tuple(sample), abs=1e-3)


class TruthCamera(FixedCamera):
    """A simulator's scoring hook: the raw pixel a truth was asked at."""

    def truth(self, joints, pixel=None):
        self.asked = pixel
        return 1000.0


def test_the_truth_of_a_calibrated_fixation_is_at_the_raw_pixel_it_centres():
    # A fixation centres the remapped image: with the principal point 12 px off, that is
    # another scene point than the raw image's centre, and the truth must be of that one.
    raw = TruthCamera(dots(np.array([[100.0, 100.0]])), dots(np.array([[100.0, 100.0]])))
    camera = CalibratedStereoCamera(raw, calibration(), CAM)
    assert camera.truth({"pan": 0.0}) == 1000.0
    assert raw.asked == pytest.approx((TRUE_K[0, 2], TRUE_K[1, 2]), abs=1e-6)
    # A real camera has no truth, calibrated or not.
    plain = CalibratedStereoCamera(FixedCamera(raw.left, raw.right), calibration(), CAM)
    assert not hasattr(plain, "truth")


@pytest.mark.parametrize("paced", [True, False])
def test_the_calibrated_camera_paces_its_caller_as_the_raw_one_does(paced):
    # StereoCamera.paced is a class attribute, which __getattr__ never forwarded: an
    # on-demand raw camera, calibrated, told the vergence loop not to wait between cycles.
    raw = FixedCamera(dots(np.array([[100.0, 100.0]])), dots(np.array([[100.0, 100.0]])))
    raw.paced = paced
    assert CalibratedStereoCamera(raw, calibration(), CAM).paced is paced


def test_make_cameras_calibrates_by_the_config_file(tmp_path):
    path = tmp_path / "cal.toml"
    write_calibration(path, calibration())
    config = parse_config({"calibration": {"file": str(path)}})
    motion = make_motion(config)
    motion.open()
    try:
        cameras = make_cameras(config, motion)
        assert isinstance(cameras, CalibratedStereoCamera)
        assert np.array_equal(cameras.calibration.left.K, TRUE_K)
        assert not isinstance(make_cameras(config, motion, calibrated=False),
                              CalibratedStereoCamera)
        assert not isinstance(make_cameras(default_config(), motion), CalibratedStereoCamera)
        # The simulator's truth still reaches the explorer through the calibrated camera.
        assert callable(cameras.truth)
    finally:
        motion.close()


def _run_until_serving(*args: str) -> list[str]:
    """``headd run ARGS`` (the simulator, idle) until it serves and a moment after; its
    stderr lines, after a clean SIGTERM."""
    proc = subprocess.Popen([sys.executable, "-m", "headd", "run", *args], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        lines = [line.strip() for line in until_serving(proc)]
        assert lines and "serving on" in lines[-1], lines
        time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
        return lines + proc.stderr.read().strip().splitlines()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_headd_run_says_once_that_its_cameras_are_uncalibrated(tmp_path):
    config = tmp_path / "headd.toml"
    config.write_text(f'[zenoh]\nlisten = ["tcp/127.0.0.1:{free_port()}"]\n'
                      "[daemon]\nexplore_on_start = false\n")
    lines = _run_until_serving("--config", str(config))
    note = [line for line in lines if "calibration" in line]
    assert note == ["headd: no camera calibration (calibration.file): the cameras are taken "
                    "to be the nominal pinhole camera of head model 'kiel' (512x480, "
                    "f = 701.8 px)"], lines
    serving = next(i for i, line in enumerate(lines) if "serving on" in line)
    assert lines.index(note[0]) == serving + 1
    path = tmp_path / "cal.toml"
    write_calibration(path, calibration())
    lines = _run_until_serving("--config", str(config), "--calibration", str(path))
    # Not the note: the file loaded, said once.
    said = [line for line in lines if "calibration" in line]
    assert len(said) == 1 and said[0].startswith(f"headd: camera calibration loaded from "
                                                 f"{path} ("), lines
    assert uncalibrated_note(parse_config({"cameras": {"backend": "none"}})) is None


@pytest.mark.parametrize(("kwargs", "words"), [
    ({"head": "bench"}, "is of head 'bench', this is head 'sim'"),
    ({"model": "humanoid"}, "is of head model 'humanoid', this is head model 'kiel'"),
    ({"size": (640, 480)}, "is for images of 640x480, the cameras give 512x480"),
])
def test_a_calibration_of_another_head_is_refused_at_start(tmp_path, kwargs, words):
    path = tmp_path / "cal.toml"
    write_calibration(path, calibration(**kwargs))
    # The config holds the path; the assembly reads the file, before it builds anything.
    config = parse_config({"calibration": {"file": str(path)}})
    for made in (config, with_calibration(default_config(), str(path))):
        with pytest.raises(ConfigError, match=re.escape(words)):
            check_assembly(made)
    with pytest.raises(ConfigError, match=re.escape(words)):
        make_cameras(config, make_motion(config))
    result = headd("config", "check", str(_config_naming(tmp_path, path)))
    assert result.returncode == 2 and result.stdout == "", result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and words in result.stderr
    for command in (("run", "--once"), ("explore", "--scene", "plane", "--no-plot")):
        result = headd(*command, "--calibration", str(path), timeout=60)
        assert result.returncode == 2, result.stderr
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and words in lines[0], result.stderr
        assert result.stdout == ""


@pytest.mark.parametrize(("text", "words"), [
    ("[calibration\n", "not valid TOML"),
    ("", "no [camera_calibration] table"),
    (None, "left.K is not 3x3 finite numbers"),
    ("nan", "stereo.R is not a rotation"),
])
def test_a_malformed_calibration_file_is_named(tmp_path, text, words):
    path = tmp_path / "cal.toml"
    write_calibration(path, calibration())
    good = path.read_text()
    if text is None:
        text = good.replace("K = [[690.0, 0.0, 268.0], ", "K = [[690.0, 0.0], ")
    elif text == "nan":
        text = good.replace("R = [[1.0, 0.0, 0.0]", "R = [[2.0, 0.0, 0.0]")
    path.write_text(text)
    with pytest.raises(ConfigError, match=re.escape(words)):
        check_assembly(with_calibration(default_config(), str(path)))
    result = headd("run", "--once", "--calibration", str(path), timeout=60)
    assert result.returncode == 2 and words in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    result = headd("run", "--once", "--calibration", str(tmp_path / "none.toml"), timeout=60)
    assert result.returncode == 2 and "cannot read calibration file" in result.stderr


def _config_naming(tmp_path, calibration):
    """A config file whose calibration.file is ``calibration``."""
    config = tmp_path / "headd.toml"
    config.write_text(f"[calibration]\nfile = {json.dumps(str(calibration))}\n")
    return config


def test_the_daemons_client_takes_no_calibration(tmp_path):
    result = headd("explore", "--calibration", str(tmp_path / "cal.toml"), "--timeout", "1")
    assert result.returncode == 2
    assert result.stderr == ("headd explore: --calibration goes with --scene; the daemon's "
                             "cameras use its calibration.file (or headd run --calibration)\n")
