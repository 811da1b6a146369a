"""Real stereo pairs with ground truth from chessboard views: the saved calibration pairs
(``left<name>.*`` beside ``right<name>.*``, by default OpenCV's stereo calibration set in
Debian's ``opencv-doc``, 9x6 inner corners), rectified with the calibration headd makes of
them, the board's plane giving the true disparity of every pixel on the board.

The cameras are calibrated by headd's own path (:func:`headd.calibration.solve.calibrate`
on :func:`headd.calibration.images.from_directory`'s views); each pair is rectified
(``cv2.stereoRectify``, the principal points made one, so disparity is x_left - x_right);
the board's corners, undistorted into the rectified frames, are triangulated and a plane
fitted through them (least squares, by SVD); the truth at a rectified left pixel (u, v)
is the disparity of the point where its ray meets that plane, f B / Z, an affine
function of (u, v). It is known inside the board's outline (the inner corners' grid
extended by half a square: the outer squares, not the board's edge) and 0 elsewhere,
Middlebury's "unknown". The images keep the cameras' own noise, blur and lens.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from headd.calibration.board import Board
from headd.calibration.errors import CalibrationError
from headd.calibration.images import measure, pairs_in, read_grey
from headd.calibration.solve import Calibration, View, calibrate

OPENCV_BOARD = Board(9, 6, 25.0)      # the square's size does not enter the disparity
MARGIN_SQUARES = 0.5                  # the outline: the corners' grid, half a square out


@dataclass(frozen=True)
class Rectification:
    """The pair's rectifying rotations and projections (``cv2.stereoRectify``'s) and each
    camera's remap tables, for images of ``size`` (width, height)."""

    R1: np.ndarray
    R2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    maps: tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
    size: tuple[int, int]

    @property
    def focal_baseline(self) -> float:
        """f B in px x mm: the disparity of a point is this over its depth Z (mm)."""
        return float(-self.P2[0, 3])


@dataclass(frozen=True)
class BoardPair:
    """One rectified view of the board: both images, the true disparity (0 off the
    board), the plane's disparity a u + b v + c as (a, b, c), and the board's corners in
    each rectified image (N, 2)."""

    name: str
    left: np.ndarray
    right: np.ndarray
    truth: np.ndarray
    plane: np.ndarray
    corners_left: np.ndarray
    corners_right: np.ndarray


def rectification(cal: Calibration) -> Rectification:
    """The rectification of ``cal``'s pair, all of each rectified image valid (alpha 0)."""
    size = cal.image_size
    R1, R2, P1, P2 = cv2.stereoRectify(
        cal.left.K, cal.left.dist, cal.right.K, cal.right.dist, size, cal.stereo.R,
        cal.stereo.T.reshape(3, 1).astype(np.float64), flags=cv2.CALIB_ZERO_DISPARITY,
        alpha=0)[:4]
    maps = tuple(cv2.initUndistortRectifyMap(fit.K, fit.dist, R, P, size, cv2.CV_32FC1)
                 for fit, R, P in ((cal.left, R1, P1), (cal.right, R2, P2)))
    return Rectification(R1, R2, P1, P2, maps, size)      # type: ignore[arg-type]


def rectified_points(points: np.ndarray, K: np.ndarray, dist: np.ndarray, R: np.ndarray,
                     P: np.ndarray) -> np.ndarray:
    """Raw image points (N, 2) in the rectified image (N, 2)."""
    return cv2.undistortPoints(points.reshape(-1, 1, 2).astype(np.float64), K, dist,
                               R=R, P=P).reshape(-1, 2)


def plane_disparity(rect: Rectification, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """(a, b, c) of the disparity a u + b v + c of the plane through the triangulated
    corners (rectified (N, 2) in each image)."""
    X = cv2.triangulatePoints(rect.P1, rect.P2, left.T, right.T)
    X = (X[:3] / X[3]).T
    centre = X.mean(axis=0)
    normal = np.linalg.svd(X - centre)[2][2]
    # On the plane n.X = k a pixel's ray X = Z ((u - cx) / f, (v - cy) / f, 1) meets it
    # at 1 / Z = (n_x (u - cx) / f + n_y (v - cy) / f + n_z) / k; the disparity is f B / Z.
    f, cx, cy = rect.P1[0, 0], rect.P1[0, 2], rect.P1[1, 2]
    scale = rect.focal_baseline / float(normal @ centre)
    a, b = scale * normal[0] / f, scale * normal[1] / f
    return np.array([a, b, scale * normal[2] - a * cx - b * cy])


def outline(board: Board, corners: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """The board's pixels (bool, ``shape``): the grid of ``corners`` (rectified, so a
    homography of the board's plane) extended by ``MARGIN_SQUARES``."""
    grid = board.object_points()[:, :2] / board.square_mm
    H = cv2.findHomography(grid.astype(np.float64), corners)[0]
    m, c, r = MARGIN_SQUARES, board.columns - 1, board.rows - 1
    quad = np.array([[-m, -m], [c + m, -m], [c + m, r + m], [-m, r + m]], np.float64)
    polygon = cv2.perspectiveTransform(quad.reshape(-1, 1, 2), H).reshape(-1, 2)
    mask = np.zeros(shape, np.uint8)
    cv2.fillPoly(mask, [np.rint(polygon).astype(np.int32)], 1)
    return mask.astype(bool)


def board_pair(view: View, left: np.ndarray, right: np.ndarray, cal: Calibration,
               rect: Rectification) -> BoardPair:
    """The view's images rectified and the true disparity on the board."""
    assert view.left is not None and view.right is not None
    cl = rectified_points(view.left, cal.left.K, cal.left.dist, rect.R1, rect.P1)
    cr = rectified_points(view.right, cal.right.K, cal.right.dist, rect.R2, rect.P2)
    a, b, c = plane_disparity(rect, cl, cr)
    h, w = left.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    truth = np.where(outline(cal.board, cl, (h, w)), a * u + b * v + c, 0.0)
    images = [cv2.remap(img, *maps, cv2.INTER_LINEAR)
              for img, maps in zip((left, right), rect.maps, strict=True)]
    return BoardPair(f"board{view.name}", images[0], images[1],
                     np.maximum(truth, 0.0).astype(np.float32),
                     np.array([a, b, c]), cl, cr)


def board_pairs(directory: Path, board: Board = OPENCV_BOARD) -> list[BoardPair]:
    """Every saved pair in ``directory`` in which both cameras found the board, rectified
    with the calibration made of them all; [] where there are no saved pairs, and a
    CalibrationError where they do not calibrate."""
    try:
        files = pairs_in(directory)
    except CalibrationError:
        return []
    shots = [(name, read_grey(lp), read_grey(rp)) for name, lp, rp in files]
    views, size = measure(shots, board)
    cal = calibrate(views, board, size)
    rect = rectification(cal)
    return [board_pair(view, left, right, cal, rect)
            for view, (_, left, right) in zip(views, shots, strict=True) if view.both]
