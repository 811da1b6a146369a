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
    near = cv2.dilate(measured.view(np.uint8), _row_kernel()).view(bool)
    stop = measured | (textured & ~near)      # a span ends at either
    # From here on only the runs between two stops no farther apart than a span, run by
    # run: on a well-measured map a few per cent of the pixels (each pixel's nearest
    # stops found over whole arrays took 3 times as long).
    left_at, right_at = _bounded_runs(stop, span)
    flat_d, flat_measured = d.ravel(), measured.ravel()
    d_left, d_right = flat_d[left_at], flat_d[right_at]
    length = (right_at - left_at).astype(np.float32)
    ends = flat_measured[left_at] & flat_measured[right_at]
    ends &= np.abs(d_right - d_left) <= 1.0 + np.float32(params.fill_slope) * length
    left_at, right_at, length = left_at[ends], right_at[ends], length[ends]
    d_left, d_right = d_left[ends], d_right[ends]
    # Each run's pixels (their offset from the run's left end), beside their run's ends.
    inside = right_at - left_at - 1
    offset = np.arange(1, int(inside.sum()) + 1, dtype=np.int32) \
        - np.repeat(np.cumsum(inside, dtype=np.int32) - inside, inside)
    at = np.repeat(left_at, inside) + offset
    line = np.repeat(d_left, inside) + offset / np.repeat(length, inside) \
        * np.repeat(d_right - d_left, inside)
    # The descent's own estimate there (from the coarser levels, whose filters reach
    # across the span) must not contradict the line: else its ends are two surfaces.
    ends = np.abs(line - flat_d[at]) <= params.fill_agreement_px
    if not ends.any():
        return d, measured
    filled, valid = d.copy(), measured.copy()
    at = at[ends]
    filled.ravel()[at] = line[ends]
    valid.ravel()[at] = True
    return filled, valid


def _bounded_runs(stop: np.ndarray, span: int) -> tuple[np.ndarray, np.ndarray]:
    """The runs of non-stops along the rows that have a stop at each end, the two at most
    ``span`` columns apart: the flat indices (into ``stop``) of each such run's ends."""
    h, w = stop.shape
    padded = np.ones((h, w + 1), bool)     # a stop after each row: no run goes on
    padded[:, :w] = stop                   # into the next one
    flat = padded.ravel()
    changes = np.flatnonzero(flat[1:] != flat[:-1]) + 1   # a run's start, its stop after
    first_start = 0 if flat[0] else 1      # a run at the very start has no stop before it
    starts, stops_after = changes[first_start::2], changes[first_start + 1::2]
    row, first = np.divmod(starts, w + 1)
    after = stops_after - row * (w + 1)
    keep = (first > 0) & (after < w) & (after - first + 1 <= span)
    row, first, after = row[keep], first[keep], after[keep]
    return (row * w + first - 1).astype(np.int32), (row * w + after).astype(np.int32)


@lru_cache(maxsize=1)
def _row_kernel() -> np.ndarray:
    return np.ones((1, 2 * EDGE_REACH_PX + 1), np.uint8)
