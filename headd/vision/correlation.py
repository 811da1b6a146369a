"""A coarse disparity search by normalised cross-correlation, for what phase cannot reach.

The phase difference tells a disparity only within half a wavelength (3 of a level's
pixels; 96 px at the 16x15 level of a 512x480 image), and wraps beyond: a vergence loop
started further off would be sent the wrong way. After a saccade, the centre of the
left image is therefore first searched for in the right one over a wide range at a
coarse level, with one ``cv2.matchTemplate``; the phase takes over from there.
"""

from __future__ import annotations

import cv2
import numpy as np

from headd.vision.pair import check_pair
from headd.vision.pyramid import downsample


def correlation_shift(left: np.ndarray, right: np.ndarray, level: int, *,
                      max_shift: int = 8, patch: tuple[int, int] | None = None,
                      min_score: float = 0.5) -> tuple[float, float] | None:
    """(disparity in full-size px, correlation score) of the centre of the left image,
    searched over +-``max_shift`` pixels of ``level``; None when the best match scores
    under ``min_score`` (textureless, or nothing alike)."""
    left_f, right_f, _ = check_pair(left, right, level + 1)
    for _ in range(level):
        left_f, right_f = downsample(left_f), downsample(right_f)
    h, w = left_f.shape
    ph, pw = patch or (max(5, h // 3), max(7, w // 3))
    cy, cx = h // 2, w // 2
    y0, x0 = cy - ph // 2, cx - pw // 2
    template = np.ascontiguousarray(left_f[y0:y0 + ph, x0:x0 + pw])
    lo, hi = max(0, x0 - max_shift), min(w, x0 + pw + max_shift)
    band = np.ascontiguousarray(right_f[y0:y0 + ph, lo:hi])
    if band.shape[1] < pw or float(template.std()) < 1e-3:
        return None
    scores = cv2.matchTemplate(band, template, cv2.TM_CCOEFF_NORMED)[0]
    best = int(np.argmax(scores))
    score = float(scores[best])
    if not np.isfinite(score) or score < min_score:
        return None
    offset = float(best)
    if 0 < best < len(scores) - 1:          # parabola through the peak: sub-pixel
        a, b, c = scores[best - 1], scores[best], scores[best + 1]
        denom = a - 2 * b + c
        if denom < 0:
            offset += 0.5 * (a - c) / denom
    x_right = lo + offset                   # where the left patch's left edge is found
    return float((x0 - x_right) * 2 ** level), score


def _ncc(a: np.ndarray, b: np.ndarray) -> float:
    a = a.astype(np.float32) - float(a.mean())
    b = b.astype(np.float32) - float(b.mean())
    denom = float(np.sqrt((a * a).sum() * (b * b).sum()))
    return float((a * b).sum() / denom) if denom > 0 else 0.0


def patch_similarity(left: np.ndarray, right: np.ndarray, size: int = 24) -> float:
    """How alike the two images are at their centres, at zero disparity: the least
    normalised correlation of the four halves (left, right, upper, lower) of the centre
    patches. Near 1 when both cameras fixate one surface; low when they do not, or when
    one half of the patch lies on another surface (a fixation beside an occluding edge,
    which a whole-patch correlation would pass on the strength of the other half)."""
    h, w = left.shape
    cy, cx, s = h // 2, w // 2, size // 2
    rows, cols = slice(cy - s, cy + s), slice(cx - s, cx + s)
    halves = [(rows, slice(cx - s, cx)), (rows, slice(cx, cx + s)),
              (slice(cy - s, cy), cols), (slice(cy, cy + s), cols)]
    return min(_ncc(left[ys, xs], right[ys, xs]) for ys, xs in halves)
