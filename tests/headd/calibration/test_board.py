"""Finding the chessboard's corners to a fraction of a pixel (headd.calibration.board), on
boards drawn where the true corners are known."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

import headd.calibration.board as board_module
from headd.calibration.board import Board, detect

BOARD = Board(9, 6, 25.0)
SUPERSAMPLING = 8


def drawn_board(square_px: float, origin: tuple[float, float],
                size: tuple[int, int] = (400, 300)) -> tuple[np.ndarray, np.ndarray]:
    """A grey image of BOARD straight on, each pixel the mean of 8x8 samples, with its
    squares ``square_px`` wide and its first inner corner at ``origin``; and the true inner
    corners (N, 2), row by row."""
    w, h = size
    ys, xs = np.mgrid[0:h * SUPERSAMPLING, 0:w * SUPERSAMPLING]
    # Sample centres in pixel coordinates (pixel k spans k - 0.5 .. k + 0.5).
    u = (xs + 0.5) / SUPERSAMPLING - 0.5 - origin[0]
    v = (ys + 0.5) / SUPERSAMPLING - 0.5 - origin[1]
    i, j = np.floor(u / square_px), np.floor(v / square_px)
    inside = (i >= -1) & (i <= BOARD.columns - 1) & (j >= -1) & (j <= BOARD.rows - 1)
    fine = np.where(inside & ((i + j) % 2 == 0), 30.0, 220.0)
    image = fine.reshape(h, SUPERSAMPLING, w, SUPERSAMPLING).mean(axis=(1, 3))
    corners = np.array([(origin[0] + c * square_px, origin[1] + r * square_px)
                        for r in range(BOARD.rows) for c in range(BOARD.columns)])
    return np.clip(image, 0, 255).astype(np.uint8), corners


def in_order_of(found: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """``found`` in the order of ``truth`` (the detector may start at either end)."""
    flipped = np.linalg.norm(found[0] - truth[0]) > np.linalg.norm(found[0] - truth[-1])
    return found[::-1] if flipped else found


@pytest.mark.parametrize("square_px", [9.0, 13.0, 30.0])
@pytest.mark.parametrize("origin", [(80.37, 60.81), (80.0, 60.5)], ids=["between", "on"])
def test_corners_are_found_where_they_are(square_px, origin):
    # Blurred as a lens does (sharper, cornerSubPix leans up to 0.14 px towards the
    # pixel's edge; measured at this blur: 0.13 px with 9 px squares, 0.09 with 30 px;
    # the detector alone, up to 0.24); corners on the pixel grid, where cornerSubPix does
    # not move them, are kept.
    image, truth = drawn_board(square_px, origin)
    image = cv2.GaussianBlur(image, (0, 0), 1.2)
    found = detect(image, BOARD)
    assert found is not None
    assert np.abs(in_order_of(found, truth) - truth).max() < 0.15


def test_a_corner_the_subpixel_search_gave_up_on_loses_the_view(monkeypatch):
    image, truth = drawn_board(13.0, (80.37, 60.81))
    assert detect(image, BOARD) is not None
    real = cv2.cornerSubPix

    def gives_up_on_one(grey, corners, win, zero, criteria):
        start = corners.copy()
        refined = real(grey, corners, win, zero, criteria)
        # What cornerSubPix does with a corner that would run out of its window.
        off = np.linalg.norm(start.reshape(-1, 2) - truth[7], axis=1) < 1.0
        refined[off] = start[off]
        return refined

    monkeypatch.setattr(board_module.cv2, "cornerSubPix", gives_up_on_one)
    assert detect(image, BOARD) is None
