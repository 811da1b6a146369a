"""Flat spans: the pixels between two measured ones on a row where the left image has
no texture for the filter, filled by the line between them and counted as valid.

The phase measures nothing inside a textureless patch (a chessboard's square, a white
wall): only its edges carry the disparity. Between a measured pixel and the next one on
its row, with no texture between them (the left image's Gabor magnitude under its
threshold, beyond the filter's reach of the measured ones), the surface is the one the
two ends lie on; on a plane the line between them is exact. A span is filled only if it
is short (``fill_span_px``), its ends are no farther apart in disparity than a
surface slanting ``fill_slope`` px per px explains, and the line between them is within
``fill_agreement_px`` of what the coarse-to-fine descent itself estimated there
(otherwise it is most likely two surfaces, a depth edge in the flat patch). Only along
rows: the horizontal filter measures vertical edges, and the disparity is horizontal.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from headd.vision.params import PhaseParams

EDGE_REACH_PX = 4    # texture this near a measured pixel is that pixel's edge: the
#                      filter's reach (3 px) and one more


def fill_flat_spans(d: np.ndarray, measured: np.ndarray, textured: np.ndarray,
                    params: PhaseParams) -> tuple[np.ndarray, np.ndarray]:
    """``d`` with the flat spans filled, and the valid pixels (the measured and the
    filled ones). ``textured``: where the left image has texture for the filter (bool);
    all three on the map's grid."""
    span = params.fill_span_px
    if span <= 0:
        return d, measured
    h, w = d.shape
    near = cv2.dilate(measured.view(np.uint8), _row_kernel()).view(bool)
    stop = measured | (textured & ~near)      # a span ends at either
    cols = _columns((h, w))
    left_end, right_end = _nearest_stops(stop, cols, span)
    # From here on only the pixels between two stops no farther apart than a span: on
    # a well-measured map a few per cent of them.
    between = (right_end - left_end <= span) & (left_end >= 0) & (right_end < w)
    at = np.flatnonzero(between & ~stop)
    if at.size == 0:
        return d, measured
    row_start = at - at % w
    left_at = row_start + left_end.ravel()[at]
    right_at = row_start + right_end.ravel()[at]
    flat_d, flat_measured = d.ravel(), measured.ravel()
    ends = flat_measured[left_at] & flat_measured[right_at]
    d_left, d_right = flat_d[left_at], flat_d[right_at]
    length = (right_at - left_at).astype(np.float32)
    ends &= np.abs(d_right - d_left) <= 1.0 + np.float32(params.fill_slope) * length
    line = d_left + (at - left_at) / length * (d_right - d_left)
    # The descent's own estimate there (from the coarser levels, whose filters reach
    # across the span) must not contradict the line: else its ends are two surfaces.
    ends &= np.abs(line - flat_d[at]) <= params.fill_agreement_px
    filled, valid = d.copy(), measured.copy()
    at = at[ends]
    filled.ravel()[at] = line[ends]
    valid.ravel()[at] = True
    return filled, valid


def _nearest_stops(stop: np.ndarray, cols: np.ndarray,
                   reach: int) -> tuple[np.ndarray, np.ndarray]:
    """Each pixel's nearest stop on its left and on its right, within ``reach`` columns
    or more (-1 and the width where there is none that near): a running maximum (and
    minimum) by doubling steps, int16, on whole arrays: 6 times faster than numpy's
    accumulate along the rows, and spans longer than ``reach`` are not filled anyway."""
    w = stop.shape[1]
    left = np.multiply(cols + np.int16(1), stop, dtype=np.int16) - np.int16(1)
    right = np.multiply(cols - np.int16(w), stop, dtype=np.int16) + np.int16(w)
    step = 1
    while step < w and step <= reach:      # after a step of s, 2s - 1 columns seen
        # Read before written: numpy buffers the overlapping operands.
        np.maximum(left[:, step:], left[:, :-step], out=left[:, step:])
        np.minimum(right[:, :-step], right[:, step:], out=right[:, :-step])
        step *= 2
    return left, right


@lru_cache(maxsize=1)
def _row_kernel() -> np.ndarray:
    return np.ones((1, 2 * EDGE_REACH_PX + 1), np.uint8)


@lru_cache(maxsize=16)
def _columns(shape: tuple[int, int]) -> np.ndarray:
    """Each pixel's column (int16), read-only."""
    cols = np.tile(np.arange(shape[1], dtype=np.int16), (shape[0], 1))
    cols.flags.writeable = False
    return cols
