"""``headd calibrate cameras --images``: OpenCV's stereo sample pairs against plain OpenCV,
and every kind of bad input said in one line, nothing written."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from headd.calibration.board import Board
from headd.calibration.images import pairs_in
from headd.sim.photos import PHOTO_DIRECTORY
from tests.conftest import headd

SAMPLE = PHOTO_DIRECTORY              # opencv-doc's samples: its stereo calibration pairs
SAMPLE_NAMES = [f"{i:02d}" for i in range(1, 15) if i != 10]


def sample_dir() -> Path:
    if not (SAMPLE / "left01.jpg").is_file():
        pytest.skip(f"OpenCV's stereo sample pairs are not in {SAMPLE}: "
                    "apt install opencv-doc")
    return SAMPLE


def plain_opencv(folder: Path) -> dict[str, float]:
    """The figures of the issue: findChessboardCorners, cornerSubPix as OpenCV's stereo
    sample calls it (11x11), calibrateCamera, stereoCalibrate with the intrinsics fixed."""
    objects = np.zeros((54, 3), np.float32)
    objects[:, :2] = np.mgrid[0:9, 0:6].T.reshape(-1, 2)
    corners: dict[str, list] = {"left": [], "right": []}
    for name in SAMPLE_NAMES:
        found_both = []
        for side in ("left", "right"):
            image = cv2.imread(str(folder / f"{side}{name}.jpg"), cv2.IMREAD_GRAYSCALE)
            found, c = cv2.findChessboardCorners(image, (9, 6), flags=cv2.CALIB_CB_ADAPTIVE_THRESH
                                                 | cv2.CALIB_CB_NORMALIZE_IMAGE)
            if found:
                c = cv2.cornerSubPix(image, c, (11, 11), (-1, -1), (cv2.TERM_CRITERIA_MAX_ITER
                                     + cv2.TERM_CRITERIA_EPS, 30, 0.01))
            found_both.append(c if found else None)
        if all(c is not None for c in found_both):
            corners["left"].append(found_both[0])
            corners["right"].append(found_both[1])
    size = image.shape[::-1]
    obj = [objects] * len(corners["left"])
    rl, Kl, dl, _, _ = cv2.calibrateCamera(obj, corners["left"], size, None, None)
    rr, Kr, dr, _, _ = cv2.calibrateCamera(obj, corners["right"], size, None, None)
    rs = cv2.stereoCalibrate(obj, corners["left"], corners["right"], Kl, dl, Kr, dr, size,
                             flags=cv2.CALIB_FIX_INTRINSIC)[0]
    return {"left": rl, "right": rr, "stereo": rs, "fx": Kl[0, 0], "k1": dl.ravel()[0]}


def test_opencv_sample_pairs_calibrate_as_well_as_plain_opencv(tmp_path):
    folder = sample_dir()
    plain = plain_opencv(folder)
    # The figures, measured here by the same calls.
    assert plain["left"] == pytest.approx(0.41, abs=0.01)
    assert plain["right"] == pytest.approx(0.46, abs=0.01)
    assert plain["stereo"] == pytest.approx(0.45, abs=0.01)
    out = tmp_path / "cal.toml"
    result = headd("calibrate", "cameras", "--images", str(folder), "--pattern", "9x6",
                   "--out", str(out), "--json")
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["views"] == 13
    assert summary["left"]["rms_px"] <= plain["left"] + 0.02
    assert summary["right"]["rms_px"] <= plain["right"] + 0.02
    assert summary["stereo"]["rms_px"] <= plain["stereo"] + 0.02
    assert summary["left"]["fx"] == pytest.approx(536, rel=0.01)
    assert summary["left"]["dist"][0] == pytest.approx(-0.27, abs=0.03)
    for side in ("left", "right"):
        assert set(summary[side]) >= {"rms_px", "fx", "fy", "cx", "cy", "dist"}
        assert len(summary[side]["dist"]) == 5
    assert set(summary["stereo"]) >= {"rms_px", "baseline_mm", "rotation_deg"}
    assert len(summary["stereo"]["rotation_deg"]) == 3
    assert out.is_file() and "13 views: coverage left 13 views" in result.stderr


def test_pairs_are_matched_by_name_and_other_files_ignored(tmp_path):
    for name in ("left01.png", "right01.png", "left02.jpg", "right02.jpg", "left03.png",
                 "right04.png", "left.png", "right.png", "notes.txt", "left05.yml",
                 "right05.yml"):
        (tmp_path / name).write_bytes(b"")
    assert [n for n, _, _ in pairs_in(tmp_path)] == ["01", "02"]


def board_image(board: Board, size=(640, 480), shift=(0, 0)) -> np.ndarray:
    """A flat board drawn straight on: enough to be found (not to calibrate well)."""
    image = np.full(size[::-1], 200, np.uint8)
    square = 40
    x0, y0 = 60 + shift[0], 60 + shift[1]
    for j in range(board.rows + 1):
        for i in range(board.columns + 1):
            if (i + j) % 2 == 0:
                cv2.rectangle(image, (x0 + i * square, y0 + j * square),
                              (x0 + (i + 1) * square - 1, y0 + (j + 1) * square - 1), 20, -1)
    return image


def write_pair(folder: Path, name: str, left: np.ndarray, right: np.ndarray) -> None:
    cv2.imwrite(str(folder / f"left{name}.png"), left)
    cv2.imwrite(str(folder / f"right{name}.png"), right)


def fails(tmp_path: Path, folder: Path, *words: str, pattern: str = "9x6") -> str:
    out = tmp_path / "cal.toml"
    info = tmp_path / "info"
    result = headd("calibrate", "cameras", "--images", str(folder), "--pattern", pattern,
                   "--out", str(out), "--camera-info", str(info))
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    problem = [line for line in lines if not line.startswith("headd calibrate:")]
    assert len(problem) == 1, result.stderr
    assert problem[0].startswith("headd calibrate cameras: ")
    assert "Traceback" not in result.stderr
    for word in words:
        assert word in problem[0], problem[0]
    assert not out.exists() and not info.exists()
    assert list(tmp_path.glob(".cal.toml.*")) == []
    return problem[0]


def test_a_directory_without_pairs(tmp_path):
    folder = tmp_path / "images"
    folder.mkdir()
    cv2.imwrite(str(folder / "left01.png"), np.zeros((48, 64), np.uint8))
    cv2.imwrite(str(folder / "right02.png"), np.zeros((48, 64), np.uint8))
    fails(tmp_path, folder, "no image pairs", str(folder))
    fails(tmp_path, tmp_path / "missing", "not a directory")


def test_a_board_found_in_no_view(tmp_path):
    folder = tmp_path / "images"
    folder.mkdir()
    blank = np.full((480, 640), 128, np.uint8)
    for name in ("01", "02", "03", "04"):
        write_pair(folder, name, blank, blank)
    fails(tmp_path, folder, "found in 0 of 4 views", "9x6")


def test_too_few_views_of_the_board(tmp_path):
    folder = tmp_path / "images"
    folder.mkdir()
    board = Board(9, 6, 25.0)
    write_pair(folder, "01", board_image(board), board_image(board, shift=(20, 10)))
    write_pair(folder, "02", board_image(board, shift=(30, 0)), board_image(board))
    fails(tmp_path, folder, "found in 2 of 2 views", "need at least 3")


def test_another_board_than_the_pattern_given(tmp_path):
    folder = tmp_path / "images"
    folder.mkdir()
    board = Board(9, 6, 25.0)
    for name in ("01", "02", "03"):
        write_pair(folder, name, board_image(board), board_image(board))
    fails(tmp_path, folder, "7x5", pattern="7x5")


def test_mismatched_image_sizes(tmp_path):
    board = Board(9, 6, 25.0)
    folder = tmp_path / "pair"
    folder.mkdir()
    write_pair(folder, "01", board_image(board), board_image(board, size=(600, 480)))
    fails(tmp_path, folder, "image sizes differ", "right01", "600x480", "640x480")
    shutil.rmtree(folder)
    folder.mkdir()
    write_pair(folder, "01", board_image(board), board_image(board))
    write_pair(folder, "02", board_image(board, size=(800, 600)),
               board_image(board, size=(800, 600)))
    fails(tmp_path, folder, "image sizes differ", "left02", "800x600")


def test_bad_pattern_and_square_size(tmp_path):
    for pattern, words in (("9-6", "COLUMNSxROWS"), ("6x6", "no orientation"),
                           ("2x5", "at least 3x3")):
        result = headd("calibrate", "cameras", "--images", str(tmp_path), "--pattern", pattern)
        assert result.returncode == 2 and words in result.stderr, result.stderr
    result = headd("calibrate", "cameras", "--images", str(tmp_path), "--square-mm", "-3")
    assert result.returncode == 2 and "--square-mm" in result.stderr


def test_views_all_alike_determine_nothing(tmp_path):
    folder = tmp_path / "images"
    folder.mkdir()
    board = Board(9, 6, 25.0)
    for name in ("01", "02", "03", "04"):
        write_pair(folder, name, board_image(board), board_image(board))
    fails(tmp_path, folder, "the fit of the left camera failed", "tilt the board")
