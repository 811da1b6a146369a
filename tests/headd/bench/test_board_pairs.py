"""The stereo calibration pairs of opencv-doc as real pairs with ground truth: the board's
plane, from headd's calibration of them, gives the true disparity on the board."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from headd.bench import real_vision as rv
from headd.bench.board_pairs import board_pairs


@pytest.fixture(scope="module")
def boards():
    if not (rv.OPENCV_SAMPLES / "left01.jpg").is_file():
        pytest.skip(f"OpenCV's stereo sample pairs are not in {rv.OPENCV_SAMPLES}: "
                    "apt install opencv-doc")
    return board_pairs(rv.OPENCV_SAMPLES)


def test_the_true_disparity_at_the_corners_is_their_measured_disparity(boards):
    assert [b.name for b in boards] == [f"board{i:02d}" for i in range(1, 15) if i != 10]
    for b in boards:
        assert b.left.shape == b.right.shape == b.truth.shape == (480, 640)
        # Rectified: a corner lies on the same row in both images (the calibration's
        # real error, about 0.15 px RMS).
        rows = b.corners_left[:, 1] - b.corners_right[:, 1]
        assert np.sqrt(np.mean(rows ** 2)) < 0.3, b.name
        measured = b.corners_left[:, 0] - b.corners_right[:, 0]
        u, v = b.corners_left.T
        a, bb, c = b.plane
        error = a * u + bb * v + c - measured
        assert np.sqrt(np.mean(error ** 2)) < 0.2 and np.abs(error).max() < 0.5, b.name
        # The map is the plane on the board, 0 (unknown) off it.
        known = b.truth > 0
        yy, xx = np.nonzero(known)
        assert np.allclose(b.truth[yy, xx], a * xx + bb * yy + c, atol=1e-3)
        assert 0.1 < known.mean() < 0.5, b.name
        inside = np.rint(b.corners_left).astype(int)
        assert known[inside[:, 1], inside[:, 0]].all(), b.name
        # The outline: half a square beyond the outer corners, not the whole image.
        assert not known[0].any() and not known[-1].any()


def test_semi_global_matching_agrees_with_the_board_truth(boards):
    """StereoSGBM with all eight paths (MODE_HH) on fixated crops of every board pair:
    no bias against the plane's disparity (the median signed error within 0.3 px) and a
    median |error| of a few tenths of a pixel; the truth shifted by one pixel is biased
    by about that (so the test can fail). SGBM's default five paths, all from above,
    carry the disparity down the board's flat squares: biased by up to 1.3 px on the
    boards most slanted top to bottom."""
    lo, n = rv.RANGE
    sgbm = cv2.StereoSGBM_create(minDisparity=lo, numDisparities=n, blockSize=9,
                                 P1=8 * 81, P2=32 * 81, uniquenessRatio=10,
                                 speckleWindowSize=100, speckleRange=2,
                                 mode=cv2.STEREO_SGBM_MODE_HH)
    absolute, bias, shifted = [], [], []
    for b in boards:
        pair = rv.Pair(b.name, b.left, b.right, b.truth, rv.BOARD_CROP)
        fix = rv.fixations(pair, 4)
        assert len(fix) == 4, b.name
        errors = []
        for f in fix:
            d, valid = rv.opencv_map(sgbm, f.left, f.right)
            m = valid & f.scored
            errors.append(d[m] - f.truth[m])
        e = np.concatenate(errors)
        absolute.append(float(np.median(np.abs(e))))
        bias.append(float(np.median(e)))
        shifted.append(float(np.median(e - 1.0)))
    assert max(np.abs(bias)) < 0.3, bias
    assert max(absolute) < 1.0 and float(np.median(absolute)) < 0.6, absolute
    assert min(np.abs(shifted)) > 0.7, shifted


def test_rectification_keeps_the_cameras_own_images(boards):
    """The rectified images are the photographs remapped (their blur and noise), not
    resampled to something else: the board's corners are found in them again."""
    b = boards[0]
    found, corners = cv2.findChessboardCorners(b.left, (9, 6))
    assert found
    corners = corners.reshape(-1, 2)
    nearest = np.linalg.norm(corners[:, None] - b.corners_left[None], axis=2).min(axis=1)
    assert np.median(nearest) < 1.0
