"""What the dense map checks and mends at its finest level, after the coarse-to-fine
descent: the left-right consistency of its matches, and the noise of single pixels.

A phase that locked onto the wrong period, or a pixel of the left image that the right
one does not see (an occlusion beside a depth edge), passes every test of one image's
phases: the other image's map disagrees with it there. The right image's map is one
pass one level above the finest (``headd.vision.dense``), started from the estimate of
the level above that carried across, so the check costs a pass on a quarter of the
pixels, not a second descent.

Each measured pixel is one filter's phase, noisy by itself where a block matcher
averages 81; the mean of the measured pixels of a small window that agree with it
within ``outlier_px`` averages the noise and keeps depth edges.
"""

from __future__ import annotations

import cv2
import numpy as np

from headd.vision.params import PhaseParams


def carried_across(d: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """The right image's disparity (x_left - x_right, at right-image columns) from a
    left-image map ``d``: d_R(x) = d_L(x + d_L(x)), one fixed-point step (exact where the
    disparity is locally constant; the right image's pass refines it)."""
    return cv2.remap(d, cv2.add(xs, d), ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def consistent(d_left: np.ndarray, d_right: np.ndarray, xs: np.ndarray, ys: np.ndarray,
               tolerance_px: float) -> np.ndarray:
    """Where the left map's match, looked up in the right map, points back to within
    ``tolerance_px`` (bool)."""
    back = cv2.remap(d_right, cv2.subtract(xs, d_left), ys, cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE)
    return cv2.compare(cv2.absdiff(back, d_left), tolerance_px, cv2.CMP_LE).view(bool)


def smoothed(d: np.ndarray, measured: np.ndarray, params: PhaseParams) -> np.ndarray:
    """``d`` with each measured pixel replaced by the mean of the measured pixels of its
    ``smooth_window`` (image pixels; on the map's row grid) where that mean is within
    ``outlier_px`` of it: a pixel beside a depth edge, whose mean mixes two surfaces,
    keeps its own value."""
    k = params.smooth_window
    if k <= 1:
        return d
    window = (k, max(1, k // params.row_step) | 1)
    weight = measured.astype(np.float32)
    mean = cv2.divide(cv2.boxFilter(cv2.multiply(d, weight), -1, window),
                      cv2.boxFilter(weight, -1, window))
    use = measured & (cv2.absdiff(mean, d) <= params.outlier_px)
    out = d.copy()
    cv2.copyTo(mean, use.view(np.uint8), out)
    return out
