"""Measurements at one pyramid level, without the coarse-to-fine descent: the centre
disparity for the vergence loop (at level 0 the plane through the dense map of the
central crop, ``vision.surface``), the confidence energy for the gaze controller, and
everything a level sees (for figures)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from headd.vision.confidence import confidence_thresholds, kept, magnitude_floor
from headd.vision.pair import check_pair
from headd.vision.params import DEFAULT_PARAMS, PhaseParams
from headd.vision.phase import (
    PHASE_UNITS,
    LeftSide,
    clear_border,
    left_side,
    measure,
    phased,
    polar_response,
    right_thresholds,
)
from headd.vision.pyramid import downsample
from headd.vision.surface import centre_surface

# Level 0's centre disparity: the plane through the dense map within this radius, the
# map of a crop twice that each way (96x96) over 2 levels, grown from 8 px (a small
# object before a wall keeps its own plane). Chosen on the tuning set of ``headd bench
# vision --real`` (docs/vision.md): radius 16 or 20 px, 3 levels, or a crop of 64 or
# 80 px were further from the boards' truth; 128 px costs 1.5 times as much; grown from
# 16 px the linear-unit experiment's vergence took in the wall behind an object.
CENTRE_RADIUS_PX = 24
CENTRE_LEVELS = 2
CENTRE_GROWN_FROM_PX = 8


@dataclass
class LevelMaps:
    """What one level of the pyramid sees (for figures and diagnostics)."""

    level: int
    left: np.ndarray
    right: np.ndarray
    magnitude_left: np.ndarray
    magnitude_right: np.ndarray
    phase_left: np.ndarray
    phase_right: np.ndarray
    confidence: np.ndarray          # bool
    disparity: np.ndarray           # full-resolution pixels


def level_maps(left: np.ndarray, right: np.ndarray, level: int, floor: float,
               params: PhaseParams = DEFAULT_PARAMS) -> LevelMaps:
    """Everything one level sees at full resolution, without warping (for figures)."""
    every_row = replace(params, row_step=1)
    left_level = left_side(phased(*polar_response(left, every_row)), floor, every_row)
    pr = phased(*polar_response(right, every_row))
    d, reliable = measure(left_level, pr, *right_thresholds(left_level, pr, floor, every_row),
                          every_row)
    to_rad = np.float32(1.0 / PHASE_UNITS)
    pl = left_level.phased
    return LevelMaps(level, left, right, pl.magnitude, pr.magnitude,
                     pl.phase.astype(np.float32) * to_rad, pr.phase.astype(np.float32) * to_rad,
                     reliable, np.where(reliable, d, 0).astype(np.float32) * 2 ** level)


def _pair_at_level(left: np.ndarray, right: np.ndarray, level: int,
                   params: PhaseParams) -> tuple[np.ndarray, np.ndarray, float]:
    """The checked pair downsampled to ``level``, and the magnitude floor of the full-size
    left image."""
    left_f, right_f, _ = check_pair(left, right, level + 1)
    floor = magnitude_floor(left_f, params)
    for _ in range(level):
        left_f, right_f = downsample(left_f), downsample(right_f)
    return left_f, right_f, floor


def center_disparity(left: np.ndarray, right: np.ndarray, level: int, *, window: int = 3,
                     params: PhaseParams = DEFAULT_PARAMS) -> float | None:
    """Dc for the vergence loop, in full-resolution pixels, or None where the texture
    does not allow an answer.

    The median of the confident disparities in the ``window`` x ``window`` window (3 in
    the paper) at the centre of ``level`` (0 = full size). Computes only what that level
    needs: the pyramid down to it, the magnitudes for the confidence thresholds, and the
    phases in the window.

    At level 0, where the loop ends and its residual is within a pixel or so, a window
    with nothing confident does not give up: the answer is then the plane through the
    dense map of the central crop, grown from the centre out to ``CENTRE_RADIUS_PX``
    (``vision.surface``; None with fewer than 40 valid pixels): a flat patch, the
    dense map filled across it from its edges. The window comes first where it
    answers: the plane, taken always, was as right on the real pairs' crops but moved
    the linear-unit experiment's far vergence from 10.3 to 13.4 mm (docs/vision.md)."""
    if isinstance(level, bool) or not isinstance(level, (int, np.integer)) or level < 0:
        raise ValueError(f"level must be a non-negative integer, not {level!r}")
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) \
            or window < 1 or window % 2 == 0:
        raise ValueError(f"window must be a positive odd integer, not {window!r}")
    found = _window_disparity(left, right, level, window, params)
    if found is not None or level > 0:
        return found
    surface = centre_surface(left, right, CENTRE_RADIUS_PX, levels=CENTRE_LEVELS,
                             grown_from_px=CENTRE_GROWN_FROM_PX, params=params)
    return None if surface is None else surface.disparity_px


def _window_disparity(left: np.ndarray, right: np.ndarray, level: int, window: int,
                      params: PhaseParams) -> float | None:
    """The paper's measure: the median of the window's confident disparities."""
    left_f, right_f, floor = _pair_at_level(left, right, level, params)
    filt = params.filter
    mag_l = cv2.magnitude(*filt.respond(left_f, params.row_step))
    mag_r = cv2.magnitude(*filt.respond(right_f, params.row_step))
    thr_l, thr_r, thr_sum = confidence_thresholds(mag_l, mag_r, floor=floor, params=params)
    h, w = left_f.shape
    cy, cx = h // 2, w // 2
    half = window // 2
    r = half + filt.size // 2 + 1   # the window, the filter's and the derivative's reach
    ys, xs = slice(max(cy - r, 0), cy + r + 1), slice(max(cx - r, 0), cx + r + 1)
    # The phases of the few rows around the centre: every row of them.
    every_row = replace(params, row_step=1)
    pl = phased(*polar_response(np.ascontiguousarray(left_f[ys, xs]), every_row))
    pr = phased(*polar_response(np.ascontiguousarray(right_f[ys, xs]), every_row))
    left_window = LeftSide.build(pl, thr_l, np.empty(0, np.float32), every_row)
    d, reliable = measure(left_window, pr, thr_r, thr_sum, every_row)
    oy, ox = cy - ys.start, cx - xs.start
    win = (slice(max(oy - half, 0), oy + half + 1), slice(max(ox - half, 0), ox + half + 1))
    ok = reliable[win]
    if not ok.any():
        return None
    return float(np.median(d[win][ok])) * 2 ** level


def confidence_energy(left: np.ndarray, right: np.ndarray, level: int, *,
                      params: PhaseParams = DEFAULT_PARAMS) -> tuple[np.ndarray, np.ndarray]:
    """The confidence map c(x) of §5.1 at ``level``: the sum of the two images' Gabor
    magnitudes, each zero below its threshold (float32), and where it passes the sum's
    threshold (bool). Its local maxima are the gaze controller's candidates."""
    left_f, right_f, floor = _pair_at_level(left, right, level, params)
    mag_l = cv2.magnitude(*params.filter.respond(left_f))
    mag_r = cv2.magnitude(*params.filter.respond(right_f))
    thr_l, thr_r, thr_sum = confidence_thresholds(mag_l, mag_r, floor=floor, params=params)
    energy = kept(mag_l, thr_l) + kept(mag_r, thr_r)
    confident = (mag_l >= thr_l) & (mag_r >= thr_r) & (energy >= thr_sum)
    clear_border(confident, replace(params, row_step=1))
    return energy, confident
