"""The vergence loop's centre disparity at level 0 where the centre itself has no
texture: inside a flat square of a slanted chessboard, as on the calibration pairs of
``headd bench vision --real``."""

from __future__ import annotations

import numpy as np
import pytest

from headd.vision import center_disparity, level_maps
from headd.vision.confidence import magnitude_floor
from headd.vision.params import DEFAULT_PARAMS
from headd.vision.synthetic import shifted_pair, to_uint8

SQUARE_PX = 28          # the boards' squares in their 256x256 crops: 20-35 px


def board_pair(dc: float, slope: tuple[float, float], seed: int,
               shape: tuple[int, int] = (256, 256)) -> tuple[np.ndarray, np.ndarray]:
    """A chessboard with edges about 1.5 px wide on a plane whose disparity
    (x_left - x_right) is ``dc`` at the image centre and rises by ``slope`` px per px
    across and down, the centre in the middle of a square; each image rendered exactly
    (no resampling) with sensor noise of 1 grey level, uint8."""
    h, w = shape
    cy, cx = h // 2, w // 2
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)

    def board(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        def edges(t: np.ndarray, centre: int) -> np.ndarray:
            return np.tanh(6.0 * np.sin(np.pi * (t - centre + SQUARE_PX / 2) / SQUARE_PX))
        return 128.0 + 80.0 * edges(u, cx) * edges(v, cy)

    bx, by = slope
    # The left column a right pixel sees: x_r = x - (dc + bx (x - cx) + by (y - cy)).
    seen = (xs + dc - bx * cx + by * (ys - cy)) / (1.0 - bx)
    rng = np.random.default_rng(seed)
    left, right = (np.clip(np.rint(board(u, ys) + rng.normal(0.0, 1.0, shape)), 0, 255)
                   .astype(np.uint8) for u in (xs, seen))
    return left, right


@pytest.mark.parametrize("slope", [(0.0, 0.0), (0.06, 0.03), (-0.08, 0.05)])
@pytest.mark.parametrize("dc", [-0.6, 0.37, 0.7])
def test_the_centre_answers_inside_a_flat_square_from_the_board_around_it(dc, slope):
    for seed in range(2):
        left, right = board_pair(dc, slope, seed)
        # The phase has nothing confident in the loop's windows there (3x3 and 7x7) ...
        floor = magnitude_floor(left.astype(np.float32), DEFAULT_PARAMS)
        confident = level_maps(left, right, 0, floor).confidence
        assert not confident[125:132, 125:132].any()
        # ... the board around it tells the plane, the centre's disparity on it.
        for window in (3, 7):
            found = center_disparity(left, right, 0, window=window)
            assert found is not None, (seed, window)
            assert abs(found - dc) <= 0.15, (seed, window, found)


def test_the_centre_of_an_image_smaller_than_its_crop_is_measured_on_the_whole_image():
    left, right = shifted_pair(0.6, (64, 64), seed=3)
    found = center_disparity(to_uint8(left), to_uint8(right), 0)
    assert found is not None and abs(found - 0.6) <= 0.1
    with pytest.raises(ValueError, match="differ in shape"):
        center_disparity(left, right[:, :60], 0)
    with pytest.raises(ValueError, match="2-D grayscale"):
        center_disparity(np.dstack([left] * 3), np.dstack([right] * 3), 0)
