"""Whether a disparity map's match holds in the images themselves: the right image,
warped by the map, against the left one.

A phase that locked onto the wrong period at a coarse level passes the magnitude and
frequency tests of every finer level: on real photographs whole regions of a fixated
crop came out tens of pixels off so (opencv-doc's Aloe pair, ``headd bench vision
--real``: 4 of 24 crops). The images do not agree there. The test is their zero-mean
normalised correlation over a small window, invariant to gain and offset as the phase
is. It works on the map's row grid (every ``row_step``-th row) and every 2nd column, in
uint8, where OpenCV's box filters read a third as much as in float32.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from headd.vision.params import PhaseParams

COLUMN_STEP = 2     # the check on every 2nd column: on opencv-doc's Aloe crops the same
#                     pixels to 0.1 % as on every column, at half the cost


def matched(left: np.ndarray, right: np.ndarray, d: np.ndarray,
            params: PhaseParams) -> np.ndarray:
    """Where ``right`` warped by ``d`` (x_left - x_right, on ``left``'s grid) correlates
    with ``left`` at least ``min_match`` over about ``match_window`` columns and as many
    image rows (bool, ``d``'s shape). Both images uint8."""
    c = COLUMN_STEP
    k = params.match_window
    window = (max(3, k // c) | 1, max(1, k // params.row_step) | 1)
    left = np.ascontiguousarray(left[:, ::c])
    xs_c, ys_c = _every_column(d.shape)
    source = cv2.subtract(xs_c, np.ascontiguousarray(d[:, ::c]))
    warped = cv2.remap(right, source, ys_c, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    mean_l = cv2.boxFilter(left, cv2.CV_32F, window)
    mean_r = cv2.boxFilter(warped, cv2.CV_32F, window)
    var_l = cv2.subtract(cv2.sqrBoxFilter(left, cv2.CV_32F, window),
                         cv2.multiply(mean_l, mean_l))
    var_r = cv2.subtract(cv2.sqrBoxFilter(warped, cv2.CV_32F, window),
                         cv2.multiply(mean_r, mean_r))
    cov = cv2.subtract(cv2.boxFilter(cv2.multiply(left, warped, dtype=cv2.CV_16U),
                                     cv2.CV_32F, window), cv2.multiply(mean_l, mean_r))
    # cov >= t sqrt(var_l var_r), squared where cov is positive: no square root, and no
    # division by a textureless window's zero variance.
    enough = cv2.compare(cv2.multiply(cov, cov),
                         cv2.add(cv2.multiply(var_l, var_r, scale=params.min_match ** 2),
                                 1e-3), cv2.CMP_GE)
    positive = cv2.compare(cov, 0.0, cv2.CMP_GT)
    ok = cv2.bitwise_and(enough, positive).view(bool)
    return np.repeat(ok, c, axis=1)[:, :d.shape[1]]


@lru_cache(maxsize=32)
def _every_column(shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """The coordinates of a grid of ``shape`` at its every ``COLUMN_STEP``-th column."""
    rows, width = shape
    xs, ys = np.meshgrid(np.arange(0, width, COLUMN_STEP, dtype=np.float32),
                         np.arange(rows, dtype=np.float32))
    return xs, ys
