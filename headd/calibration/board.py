"""The calibration target: a planar chessboard, its object points, and finding it in an
image to a fraction of a pixel.

Detection is ``cv2.findChessboardCorners`` and then ``cv2.cornerSubPix`` with a window
sized to the board as the image shows it: a half-width of 0.3 of the smallest spacing
between neighbouring corners, so that the window stays inside the four squares around
its corner. OpenCV's stereo sample uses a fixed 11x11 half-width, which on its own
images (squares of 22-37 px) reaches into the next corners. Measured on those 13 pairs
(``headd calibrate cameras --images``, the rest unchanged): RMS left/right/stereo
0.181/0.188/0.199 px with the sized window, 0.409/0.460/0.445 px with 11x11, and a
left-out pair predicted to 0.272 against 0.522 px. ``cv2.findChessboardCornersSB``
(``CALIB_CB_ACCURACY``) gave 0.257/0.251/0.271 px (left-out 0.354) and took 16 times as
long (3.3 s against 0.2 s for the 26 images).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import cv2
import numpy as np

from headd.calibration.errors import CalibrationError

# The window's half-width as a fraction of the corner spacing (measured: 0.25-0.3 best
# on OpenCV's sample pairs; 0.4 reaches the neighbours' edges on its oblique views). Not
# wider on small boards: on the humanoid head's simulated views (spacings 8-14 px) a
# floor of 5 px held single corners that slid 2-4 px in windows of 2-4 px, but on OpenCV's
# sample pairs scaled to 0.4 (spacings 10-15 px) it slid corners 0.5-1.7 px that 0.3 held
# within 0.15 px (RMS 0.135-0.184 px against 0.088-0.097): real images decide.
SUBPIX_FRACTION = 0.3
NUDGE_PX = 0.3                   # a corner cornerSubPix left unmoved, restarted this far off
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 0.001)
_FIND_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
MAX_CORNERS = 400                # a board of more inner corners is a typing error


@dataclass(frozen=True)
class Board:
    """A chessboard of ``columns`` x ``rows`` inner corners and squares of ``square_mm``."""

    columns: int
    rows: int
    square_mm: float

    @property
    def pattern(self) -> tuple[int, int]:
        return self.columns, self.rows

    @property
    def count(self) -> int:
        return self.columns * self.rows

    def object_points(self) -> np.ndarray:
        """The inner corners on the board (N, 3) in mm, row by row, z = 0: the order in
        which :func:`detect` returns them."""
        points = np.zeros((self.count, 3), np.float32)
        grid = np.mgrid[0:self.columns, 0:self.rows].T.reshape(-1, 2)
        points[:, :2] = grid * self.square_mm
        return points

    def describe(self) -> str:
        return f"{self.columns}x{self.rows} inner corners, squares of {self.square_mm:g} mm"


def parse_pattern(text: str) -> tuple[int, int]:
    """``"9x6"``: inner corners along a row, and down a column."""
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not match:
        raise CalibrationError(f"pattern {text!r}: give the inner corners as COLUMNSxROWS, "
                               "e.g. 9x6")
    columns, rows = int(match[1]), int(match[2])
    if columns < 3 or rows < 3 or columns * rows > MAX_CORNERS:
        raise CalibrationError(f"pattern {text!r}: need at least 3x3 inner corners and at "
                               f"most {MAX_CORNERS} in all")
    if columns == rows:
        # A square grid has no orientation a detector could tell: 90 degrees apart, two
        # views of it would disagree about which corner is which.
        raise CalibrationError(f"pattern {text!r}: a board of as many columns as rows has "
                               "no orientation; use one with a different count each way")
    return columns, rows


def corner_spacing(corners: np.ndarray, board: Board) -> float:
    """The smallest distance in pixels between neighbouring corners."""
    grid = corners.reshape(board.rows, board.columns, 2)
    along = np.linalg.norm(np.diff(grid, axis=1), axis=2).min()
    down = np.linalg.norm(np.diff(grid, axis=0), axis=2).min()
    return float(min(along, down))


def detect(image: np.ndarray, board: Board, exhaustive: bool = True) -> np.ndarray | None:
    """The board's inner corners (N, 2) in pixels, row by row, or None when the whole
    board is not seen. ``image``: grey (or BGR) 8-bit.

    OpenCV's fast check looks first: an image without the whole board is given up in
    0.03 s instead of 0.2 s (simulated views, 512x480), and a board that is there is
    found as before (2 ms). It can miss a blurred, noisy or small board, so where it says
    no the full search runs too, unless not ``exhaustive`` (the simulated calibration's
    single views, half of whose images lack the board: 56 s of its 69 s)."""
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    found, corners = cv2.findChessboardCorners(grey, board.pattern,
                                               flags=_FIND_FLAGS | cv2.CALIB_CB_FAST_CHECK)
    if not found and exhaustive:
        found, corners = cv2.findChessboardCorners(grey, board.pattern, flags=_FIND_FLAGS)
    if not found:
        return None
    corners = corners.reshape(-1, 2).astype(np.float32)
    spacing = corner_spacing(corners, board)
    half = max(2, int(SUBPIX_FRACTION * spacing))
    refined = _subpixel(grey, corners, half)
    # cornerSubPix leaves a corner where the detector put it (up to 3-4 px off) when it
    # would run out of its window; such a view is not kept. A corner the detector put
    # right comes back to it from a nudge.
    stuck = np.all(refined == corners, axis=1)
    if stuck.any():
        again = _subpixel(grey, corners[stuck] + NUDGE_PX, half)
        if (np.linalg.norm(again - corners[stuck], axis=1) > NUDGE_PX / 2).any():
            return None
    return refined


def _subpixel(grey: np.ndarray, corners: np.ndarray, half: int) -> np.ndarray:
    return cv2.cornerSubPix(grey, corners.reshape(-1, 1, 2).astype(np.float32), (half, half),
                            (-1, -1), _SUBPIX_CRITERIA).reshape(-1, 2)


def edge_width(image: np.ndarray, board: Board, corners: np.ndarray) -> float:
    """How blurred the board's edges are: their mean width in pixels
    (``cv2.estimateChessboardSharpness``). About 2-3.5 px on a sharp image (OpenCV's
    sample pairs, the simulator); more when out of focus or moving."""
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    sharpness = cv2.estimateChessboardSharpness(grey, board.pattern,
                                                corners.reshape(-1, 1, 2))
    return float(sharpness[0][0])
