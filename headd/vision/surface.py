"""The surface at the centre of a fixated pair: a plane fitted to the dense disparity
around the image centre. Its value at the centre is the residual a fixation's depth is
corrected by, and the vergence loop's centre disparity at level 0 (``vision.level``):
a slanted wall fits a plane, so the fit uses every valid pixel of the disk, measured
or filled across a flat span, not the few of a 3x3 window, which on real photographs
often has nothing confident or a wrong phase (docs/vision.md). Its spread says whether
the disk held one surface."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from headd.vision.dense import disparity_map
from headd.vision.pair import check_pair
from headd.vision.params import DEFAULT_PARAMS, PhaseParams
from headd.vision.pyramid import max_levels

MIN_PIXELS = 40                  # valid pixels the disk needs for a fit
GROWN_TOLERANCE_PX = 1.0         # a grown plane's next pixels: this near the one before


@dataclass(frozen=True)
class CentreSurface:
    disparity_px: float          # the plane's disparity at the centre (x_left - x_right)
    spread_px: float             # 90th percentile of |disparity - plane| over the disk
    pixels: int                  # valid pixels in the disk


def centre_surface(left: np.ndarray, right: np.ndarray, radius_px: int = 24, *,
                   levels: int = 3, grown_from_px: int | None = None,
                   params: PhaseParams = DEFAULT_PARAMS) -> CentreSurface | None:
    """The plane d = a + b x + c y through the dense disparity valid within
    ``radius_px`` of the centre (the map taken over a window twice that radius each way,
    or the whole image where it is smaller, over ``levels`` levels or as many as so small
    a window has), or None with fewer than 40 valid pixels there. Raises ValueError for
    an unusable pair (``check_pair``).

    ``grown_from_px``: the plane of the centre's own surface, not of the whole disk: fitted
    first within that radius, then within twice it and so on up to ``radius_px``, each
    time through only the pixels within ``GROWN_TOLERANCE_PX`` of the plane before (a
    small object before a wall: the wall left out). Its spread is of those pixels."""
    left, right, _ = check_pair(left, right, 1, keep_uint8=True)
    h, w = left.shape
    r = radius_px
    cy, cx = h // 2, w // 2
    top, lead = max(cy - 2 * r, 0), max(cx - 2 * r, 0)
    win = (slice(top, min(cy + 2 * r, h)), slice(lead, min(cx + 2 * r, w)))
    crop_l, crop_r = (np.ascontiguousarray(image[win]) for image in (left, right))
    d, ok = disparity_map(crop_l, crop_r, min(levels, max_levels(crop_l.shape)),
                          params=params)
    radii = [r]
    if grown_from_px is not None:
        radii = [grown_from_px]
        while radii[-1] < r:
            radii.append(min(2 * radii[-1], r))
    found = None
    for radius in radii:
        ys, xs, disk = _disk(d.shape, cy - top, cx - lead, radius)
        near = ok & disk
        if found is not None:
            plane = found[0] + found[1] * xs + found[2] * ys
            near &= np.abs(d - plane) <= GROWN_TOLERANCE_PX
        fitted = _plane(d, near, xs, ys)
        if fitted is not None:
            found = fitted
    if found is None:
        return None
    coef, spread, count = found[:3], found[3], found[4]
    return CentreSurface(float(coef[0]), spread, count)


def _plane(d: np.ndarray, near: np.ndarray, xs: np.ndarray,
           ys: np.ndarray) -> tuple[float, float, float, float, int] | None:
    """The least-squares plane through ``d`` where ``near``: a, b, c, the spread and the
    pixel count; None with fewer than MIN_PIXELS."""
    count = int(np.count_nonzero(near))
    if count < MIN_PIXELS:
        return None
    # By its 3x3 normal equations: a third of lstsq's time here.
    A = np.stack([np.ones(count), xs[near], ys[near]])
    values = d[near].astype(np.float64)
    a, b, c = np.linalg.solve(A @ A.T, A @ values)
    spread = _percentile90(np.abs(values - (a + b * A[1] + c * A[2])))
    return float(a), float(b), float(c), spread, count


def _percentile90(values: np.ndarray) -> float:
    """np.percentile(values, 90) (linear interpolation) by a partial sort: np.percentile
    took longer than the plane's fit."""
    at = 0.9 * (values.size - 1)
    low = int(at)
    high = min(low + 1, values.size - 1)
    a, b = np.partition(values, (low, high))[[low, high]]
    return float(a + (at - low) * (b - a))


@lru_cache(maxsize=8)
def _disk(shape: tuple[int, int], cy: int, cx: int,
          radius: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each pixel's row and column offset from (cy, cx) (float64) and whether it lies
    within ``radius`` of it, read-only."""
    ys, xs = np.mgrid[-cy:shape[0] - cy, -cx:shape[1] - cx].astype(np.float64)
    disk = xs ** 2 + ys ** 2 <= radius * radius
    for a in (ys, xs, disk):
        a.flags.writeable = False
    return ys, xs, disk
