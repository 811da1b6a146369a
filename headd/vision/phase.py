"""One pyramid level's phases and one pass of the measurement (Hansen & Sommer §3.1).

Sign convention (Middlebury): disparity d = x_left - x_right, so a point at
column x of the left image is at column x - d of the right one; a point in
front of the fixation (crossed) has d > 0.

At one level the phase difference dphi = arg(z_r conj(z_l)) gives
d = dphi / w (the paper's constant-frequency model) or d = dphi / w_bar with
the local frequency w_bar = (phi_l' + phi_r') / 2 (eq. 5), which removes the
under-read of the short filter on real (broadband) texture. A pixel counts as
measured where:
- it is confident (``headd.vision.confidence``: §3.1.2);
- (local-frequency model) neither image has a phase singularity: the local
  frequency is inside the filter's band (over half its tuning frequency, and
  positive) in both, and the same in both within the filter's bandwidth;
- it is farther from the border than the filter reaches (and, in the dense map,
  its match lies inside the other image).

The phases are int16 (a phase difference then wraps by itself, as in the paper's
8-bit pipeline), and after the filter's vertical Gaussian every second row is enough
(``PhaseParams.row_step``; see ``GaborFilter.respond``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import cv2
import numpy as np

from headd.vision.confidence import image_threshold, kept, maximum_sample, sum_threshold
from headd.vision.params import DEFAULT_PARAMS, PhaseParams

# Phases are int16, 65536 steps per turn (0.0001 rad): a difference of two phases wraps
# to [-pi, pi) by itself in integer arithmetic, as in the paper's 8-bit pipeline.
PHASE_UNITS = 32768.0 / math.pi


@dataclass
class Phased:
    """One image's response at one level: magnitude, phase, and the phase advance over
    two pixels (2 phi')."""

    magnitude: np.ndarray
    phase: np.ndarray       # int16
    advance: np.ndarray     # int16, phase(x + 1) - phase(x - 1); 0 in the outer columns


def phased(magnitude: np.ndarray, angle: np.ndarray) -> Phased:
    """From the response in polar form (``cv2.cartToPolar``: angle in [0, 2 pi)); the
    angle array is scaled in place."""
    # [0, 2 pi) to [0, 65536); read as int16 that is the phase in [-pi, pi). (An angle
    # of exactly 2 pi, 65536, casts to 0: the same phase.)
    angle *= PHASE_UNITS
    phase = angle.astype(np.uint16).view(np.int16)
    advance = np.empty_like(phase)
    # Over the flattened rows: one contiguous pass, 3 times faster than row by row; the
    # differences that straddle two rows land in the outer columns, which are cleared.
    flat = phase.reshape(-1)
    np.subtract(flat[2:], flat[:-2], out=advance.reshape(-1)[1:-1])
    advance[:, ::phase.shape[1] - 1] = 0    # the outer columns: never reliable there
    return Phased(magnitude, phase, advance)


@dataclass
class Scratch:
    """Arrays to filter one level into: the vertically smoothed image (all rows), the
    real and imaginary response and its polar form (on the row grid)."""

    smooth: np.ndarray
    re: np.ndarray
    im: np.ndarray
    magnitude: np.ndarray
    angle: np.ndarray

    @classmethod
    def new(cls, shape: tuple[int, int], row_step: int) -> Scratch:
        rows, width = -(-shape[0] // row_step), shape[1]
        return cls(np.empty(shape, np.float32),
                   *(np.empty((rows, width), np.float32) for _ in range(4)))


def polar_response(image: np.ndarray, params: PhaseParams,
                   scratch: Scratch | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The filter's response on every ``row_step``-th row, as magnitude and angle."""
    filt = params.filter
    smooth = filt.smooth_vertical(image, params.row_step,
                                  out=scratch.smooth if scratch else None)
    re, im = filt.respond_horizontal(smooth, out=(scratch.re, scratch.im) if scratch else None)
    if scratch is None:
        return cv2.cartToPolar(re, im)
    return cv2.cartToPolar(re, im, scratch.magnitude, scratch.angle)


@dataclass
class LeftSide:
    """What a level's passes need of the left image, which does not change between
    them: its phases, its magnitude threshold, where it can be measured at all
    (magnitude over its threshold, a local frequency in the filter's band, away from
    the border, where the filter sees reflected content instead of the scene), and the
    band the right image's local frequency must lie in to match it."""

    phased: Phased
    sample: np.ndarray          # magnitude values the 'maximum' is taken over
    threshold: float
    kept_sample: np.ndarray     # the sample, 0 below the threshold
    ok: np.ndarray              # bool
    advance_f: np.ndarray       # float32 copy of phased.advance
    band_low: np.ndarray | None     # int16: the right image's advance must be within
    band_high: np.ndarray | None    # [band_low, band_high] (local-frequency model)

    @classmethod
    def build(cls, left: Phased, threshold: float, sample: np.ndarray,
              params: PhaseParams) -> LeftSide:
        ok = left.magnitude > threshold
        ok &= _interior(ok.shape, params.filter.size // 2, params.row_step)
        band_low = band_high = None
        if params.model == "local":
            low = _low_advance(params)
            ok &= left.advance > low
            # The right image's local frequency must be in the filter's band too, and
            # differ from the left's by no more than the filter's bandwidth allows (a
            # singularity otherwise). cv2 saturates: a bound past the int16 range is
            # no bound, as it should be. Where the left image cannot be measured the
            # band is empty (band_high 0 < band_low), so the band tests that too.
            mismatch = _max_mismatch(params)
            band_low = cv2.max(cv2.subtract(left.advance, mismatch), low + 1)
            band_high = cv2.add(left.advance, mismatch, mask=ok.view(np.uint8))
        kept_sample = kept(sample, threshold) if sample.size else sample
        return cls(left, sample, threshold, kept_sample, ok, left.advance.astype(np.float32),
                   band_low, band_high)


def left_side(left: Phased, floor: float, params: PhaseParams) -> LeftSide:
    """The left image's side of a level, its threshold taken from its own magnitudes."""
    sample = maximum_sample(left.magnitude, params.confidence_rule)
    return LeftSide.build(left, image_threshold(sample, floor, params), sample, params)


def level_sides(left: np.ndarray, right: np.ndarray, floor: float, params: PhaseParams,
                scratch: tuple[Scratch, np.ndarray] | None = None
                ) -> tuple[LeftSide, np.ndarray]:
    """What one level needs before any warp: the left image's side and the right image's
    vertical smoothing. ``scratch``: arrays to filter into."""
    left_scratch, right_smooth = scratch if scratch is not None else (None, None)
    side = left_side(phased(*polar_response(left, params, left_scratch)), floor, params)
    return side, params.filter.smooth_vertical(right, params.row_step, out=right_smooth)


def right_thresholds(left: LeftSide, right: Phased, floor: float,
                     params: PhaseParams) -> tuple[float, float]:
    """The right image's threshold and the sum's (as ``confidence_thresholds``)."""
    sample = maximum_sample(right.magnitude, params.confidence_rule)
    thr_r = image_threshold(sample, floor, params)
    return thr_r, sum_threshold(left.kept_sample, kept(sample, thr_r), params)


def _low_advance(params: PhaseParams) -> int:
    # Below half the tuning frequency (outside the filter's one-octave band) the
    # division by w_bar inflates the estimate: a singularity, like a negative frequency.
    return int(2 * params.min_frequency * params.filter.omega * PHASE_UNITS)


def _max_mismatch(params: PhaseParams) -> int:
    return int(2 * params.max_frequency_mismatch * params.filter.omega * PHASE_UNITS)


def measure(left: LeftSide, right: Phased, thr_right: float, thr_sum: float,
            params: PhaseParams) -> tuple[np.ndarray, np.ndarray]:
    """One pass at one level: the disparity (in this level's pixels) and where it was
    measured reliably — confident (§3.1.2), and, for the local-frequency model, free of
    phase singularities in both images."""
    reliable = right.magnitude > thr_right
    if params.model == "constant":
        reliable &= left.ok          # (the local model's band tests it)
    # Where both magnitudes pass their thresholds, §3.1.2's sum of the thresholded
    # magnitudes is their plain sum.
    reliable &= cv2.add(left.phased.magnitude, right.magnitude) >= thr_sum
    d = np.subtract(right.phase, left.phased.phase).astype(np.float32)   # int16: wraps
    if params.model == "constant":
        d *= 1.0 / (params.filter.omega * PHASE_UNITS)
        return d, reliable
    adv_r = right.advance
    np.logical_and(reliable, cv2.inRange(adv_r, left.band_low, left.band_high), out=reliable)
    # eq. 5: d = dphi / w_bar with w_bar = (phi_l' + phi_r') / 2 = (adv_l + adv_r) / 4;
    # where that is not positive the pixel is unreliable and only needs a finite value.
    total = adv_r.astype(np.float32)
    total += left.advance_f
    cv2.max(total, 1.0, dst=total)      # np.maximum takes 6 times as long
    return cv2.divide(d, total, scale=4.0), reliable


@lru_cache(maxsize=64)
def _interior(shape: tuple[int, int], reach: int, row_step: int) -> np.ndarray:
    """True where ``clear_border`` leaves a mask of ``shape`` alone."""
    mask = np.ones(shape, bool)
    clear_border(mask, replace(DEFAULT_PARAMS, row_step=row_step), reach)
    mask.flags.writeable = False
    return mask


def clear_border(mask: np.ndarray, params: PhaseParams, reach: int | None = None) -> None:
    """Within the filter's reach of the image border the response sees reflected
    content, not the scene: nothing there counts as measured (on a 16x15 level this
    is what keeps a corner from steering the whole coarse-to-fine descent)."""
    r = params.filter.size // 2 if reach is None else reach
    rows = -(-r // params.row_step) if mask.shape[0] > 2 * r else 0
    mask[:, :r] = False
    mask[:, -r:] = False
    if rows:
        mask[:rows] = False
        mask[-rows:] = False
