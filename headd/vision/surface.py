"""The surface at the centre of a fixated pair: a plane fitted to the dense disparity
around the image centre. Its value at the centre is the residual a fixation's depth is
corrected by (a slanted wall fits a plane, so the fit uses every measured pixel of the
disk, not the few of a 3x3 window); its spread says whether the disk held one surface."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from headd.vision.dense import disparity_map

MIN_PIXELS = 40                  # measured pixels the disk needs for a fit


@dataclass(frozen=True)
class CentreSurface:
    disparity_px: float          # the plane's disparity at the centre (x_left - x_right)
    spread_px: float             # 90th percentile of |disparity - plane| over the disk
    pixels: int                  # measured pixels in the disk


def centre_surface(left: np.ndarray, right: np.ndarray,
                   radius_px: int = 24) -> CentreSurface | None:
    """The plane d = a + b x + c y through the dense disparity measured within
    ``radius_px`` of the centre (the map taken over a window twice that radius each way,
    3 levels), or None with fewer than 40 measured pixels there."""
    h, w = left.shape[:2]
    r = radius_px
    cy, cx = h // 2, w // 2
    win = (slice(cy - 2 * r, cy + 2 * r), slice(cx - 2 * r, cx + 2 * r))
    d, ok = disparity_map(np.ascontiguousarray(left[win]), np.ascontiguousarray(right[win]),
                          levels=3)
    ys, xs = np.mgrid[-2 * r:2 * r, -2 * r:2 * r]
    near = ok & (xs ** 2 + ys ** 2 <= r * r)
    count = int(near.sum())
    if count < MIN_PIXELS:
        return None
    A = np.column_stack([np.ones(count), xs[near], ys[near]])
    coef, *_ = np.linalg.lstsq(A, d[near], rcond=None)
    spread = float(np.percentile(np.abs(d[near] - A @ coef), 90))
    return CentreSurface(float(coef[0]), spread, count)
