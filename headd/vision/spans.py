"""Flat spans: the pixels between two measured ones on a row where the left image has
no texture for the filter, filled by the line between them and counted as valid.

The phase measures nothing inside a textureless patch (a chessboard's square, a white
wall): only its edges carry the disparity. Between a measured pixel and the next one on
its row, with no texture between them (the left image's Gabor magnitude under its
threshold, beyond the filter's reach of the measured ones), the surface is the one the
two ends lie on; on a plane the line between them is exact. A span is filled only if it
is short (``fill_span_px``) and its ends are no farther apart in disparity than a
surface slanting ``fill_slope`` px per px explains (otherwise it is most likely two
surfaces, a depth edge in the flat patch). Only along rows: the horizontal filter
measures vertical edges, and the disparity is horizontal.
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
    # int16 columns: the scans and the gathers below read a quarter of what int64 would.
    left_end = np.maximum.accumulate(np.where(stop, cols, np.int16(-1)), axis=1)
    right_end = np.minimum.accumulate(np.where(stop, cols, np.int16(w))[:, ::-1],
                                      axis=1)[:, ::-1]
    rows, at = np.nonzero(~stop & (left_end >= 0) & (right_end < w))
    li, ri = left_end[rows, at].astype(np.intp), right_end[rows, at].astype(np.intp)
    length = ri - li
    d_left, d_right = d[rows, li], d[rows, ri]
    inside = (length <= span) & measured[rows, li] & measured[rows, ri]
    inside &= np.abs(d_right - d_left) <= 1.0 + params.fill_slope * length
    rows, at, li, length = rows[inside], at[inside], li[inside], length[inside]
    d_left, d_right = d_left[inside], d_right[inside]
    filled = d.copy()
    filled[rows, at] = d_left + (at - li) / length * (d_right - d_left)
    valid = measured.copy()
    valid[rows, at] = True
    return filled, valid


@lru_cache(maxsize=1)
def _row_kernel() -> np.ndarray:
    return np.ones((1, 2 * EDGE_REACH_PX + 1), np.uint8)


@lru_cache(maxsize=16)
def _columns(shape: tuple[int, int]) -> np.ndarray:
    cols = np.broadcast_to(np.arange(shape[1], dtype=np.int16), shape)
    cols.flags.writeable = False
    return cols
