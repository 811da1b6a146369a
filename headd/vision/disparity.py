"""Phase-based disparity on a pyramid (Hansen & Sommer §3).

Sign convention (Middlebury): disparity d = x_left - x_right, so a point at
column x of the left image is at column x - d of the right one; a point in
front of the fixation (crossed) has d > 0. Disparities are returned in
full-resolution pixels at every level.

At one level the phase difference dphi = arg(z_r conj(z_l)) gives
d = dphi / w (the paper's constant-frequency model) or d = dphi / w_bar with
the local frequency w_bar = (phi_l' + phi_r') / 2 (eq. 5), which removes the
under-read of the short filter on real (broadband) texture. A pixel counts as
measured where:
- both images' magnitudes pass 20 % of their maximum and their sum passes 40 %
  of its maximum (§3.1.2). The maximum is a high percentile by default, because
  one saturated pixel empties the paper's literal map; that rule is available;
- (local-frequency model) neither image has a phase singularity: the local
  frequency is inside the filter's band (over half its tuning frequency, and
  positive) in both, and the same in both within the filter's bandwidth;
- it is farther from the border than the filter reaches, and its match lies
  inside the other image.

The dense map goes coarse to fine: each level warps the right image by the
coarser estimate and measures the residual; holes are filled from measured
neighbours and a median removes outliers before the estimate goes down a level.

Three things keep it fast without changing what it computes in substance: a
helper thread makes the left pyramid and, a level ahead, the finest level's left
side and right vertical smoothing on the second core (see "the second core" below;
the map is bit for bit the one a single thread makes), the phases are int16 (a
phase difference then wraps by itself, as in the paper's 8-bit pipeline), and after
the filter's vertical Gaussian every second row is enough (see
``GaborFilter.respond``); the rows in between are interpolated.
Besides: OpenCV runs single-threaded while the dense map runs (``opencv_serial``),
a uint8 pair's first pyramid step is made in uint8 (``_pyramid``), and masks,
medians and copies use whichever of numpy and OpenCV is faster for them (each
choice measured; the comments say by how much).
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Literal, TypeVar

import cv2
import numpy as np

from headd.vision.gabor import DEFAULT_FILTER, GaborFilter
from headd.vision.pyramid import downsample, max_levels, pyramid

Model = Literal["local", "constant"]
ConfidenceRule = Literal["robust", "paper"]
_R = TypeVar("_R")


@dataclass(frozen=True)
class PhaseParams:
    filter: GaborFilter = DEFAULT_FILTER
    model: Model = "local"
    confidence_rule: ConfidenceRule = "robust"
    percentile: float = 99.0           # the "maximum" of the robust rule
    image_threshold: float = 0.20      # of each image's maximum magnitude
    sum_threshold: float = 0.40        # of the maximum of the summed magnitudes
    relative_floor: float = 1e-3       # magnitudes below this x mean intensity: no texture
    max_frequency_mismatch: float = 0.5   # |phi_l' - phi_r'| / w above this: a singularity
    min_frequency: float = 0.5         # phi' / w below this (either image): a singularity
    iterations: int = 2                # warp-and-remeasure passes at the coarsest level
    refine_iterations: int = 1         # at the finer levels, which start from an estimate
    outlier_px: float = 0.5            # finest level: off the 3x3 median by more: unreliable
    row_step: int = 2                  # phases on every 2nd row (1 or 2; see GaborFilter.respond)


DEFAULT_PARAMS = PhaseParams()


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


# ---- input checks --------------------------------------------------------------------------
def _as_image(name: str, image: object, keep_uint8: bool = False) -> np.ndarray:
    if not isinstance(image, np.ndarray):
        raise ValueError(f"{name} image must be a numpy array, not {type(image).__name__}")
    if image.ndim != 2:
        raise ValueError(f"{name} image must be 2-D grayscale, got shape {image.shape}")
    if image.dtype != np.uint8 and not np.issubdtype(image.dtype, np.floating):
        raise ValueError(f"{name} image has dtype {image.dtype}; use uint8 or a float type")
    if image.dtype != np.uint8 and not np.isfinite(image).all():
        raise ValueError(f"{name} image contains NaN or infinite values")
    if keep_uint8 and image.dtype == np.uint8:
        return image
    return image.astype(np.float32, copy=False)


def check_pair(left: object, right: object, levels: int | None, *,
               keep_uint8: bool = False) -> tuple[np.ndarray, np.ndarray, int]:
    """Validate a stereo pair and the levels asked for; float32 images (uint8 ones kept
    as they are with ``keep_uint8``) and the level count."""
    left_f = _as_image("left", left, keep_uint8)
    right_f = _as_image("right", right, keep_uint8)
    if left_f.shape != right_f.shape:
        raise ValueError(f"left and right images differ in shape: {left_f.shape} vs "
                         f"{right_f.shape}")
    size = DEFAULT_FILTER.size
    if levels is None:
        levels = max_levels(left_f.shape)
    if isinstance(levels, bool) or not isinstance(levels, (int, np.integer)) or levels < 1:
        raise ValueError(f"levels must be a positive integer, not {levels!r}")
    h, w = left_f.shape
    ch, cw = -(-h // 2 ** (levels - 1)), -(-w // 2 ** (levels - 1))
    if ch < size or cw < size:
        raise ValueError(f"a {w}x{h} image is too small for {levels} levels: the coarsest "
                         f"would be {cw}x{ch}, smaller than the {size}x{size} filter")
    return left_f, right_f, int(levels)


# ---- one level -----------------------------------------------------------------------------
# Phases are int16, 65536 steps per turn (0.0001 rad): a difference of two phases wraps
# to [-pi, pi) by itself in integer arithmetic, as in the paper's 8-bit pipeline.
_PHASE_UNITS = 32768.0 / math.pi


@dataclass
class _Phased:
    """One image's response at one level: magnitude, phase, and the phase advance over
    two pixels (2 phi')."""

    magnitude: np.ndarray
    phase: np.ndarray       # int16
    advance: np.ndarray     # int16, phase(x + 1) - phase(x - 1); 0 in the outer columns


def _phased(magnitude: np.ndarray, angle: np.ndarray) -> _Phased:
    """From the response in polar form (``cv2.cartToPolar``: angle in [0, 2 pi)); the
    angle array is scaled in place."""
    # [0, 2 pi) to [0, 65536); read as int16 that is the phase in [-pi, pi). (An angle
    # of exactly 2 pi, 65536, casts to 0: the same phase.)
    angle *= _PHASE_UNITS
    phase = angle.astype(np.uint16).view(np.int16)
    advance = np.empty_like(phase)
    # Over the flattened rows: one contiguous pass, 3 times faster than row by row; the
    # differences that straddle two rows land in the outer columns, which are cleared.
    flat = phase.reshape(-1)
    np.subtract(flat[2:], flat[:-2], out=advance.reshape(-1)[1:-1])
    advance[:, ::phase.shape[1] - 1] = 0    # the outer columns: never reliable there
    return _Phased(magnitude, phase, advance)


_SAMPLE_SIZE = 7680   # values the robust 'maximum' is taken over, at least


def _sample(values: np.ndarray, rule: ConfidenceRule) -> np.ndarray:
    """The values the 'maximum' is taken over: all of them for the paper's rule; for the
    robust rule, of a large map every 2nd or 4th ... row and column, as long as that
    leaves at least 7680 values: the 99th percentile of such a sample is within 2.3 % of
    the full map's (worst of 24 blurred-noise textures at levels 0-2), and the
    selection costs 4 to 16 times less."""
    step = 1
    if rule == "robust":
        while values.size // (4 * step * step) >= _SAMPLE_SIZE:
            step *= 2
    return values[::step, ::step].ravel()


def _top(sample: np.ndarray, rule: ConfidenceRule, percentile: float) -> float:
    if rule == "paper":
        return float(sample.max())
    k = min(sample.size - 1, int(round(percentile / 100.0 * (sample.size - 1))))
    return float(np.partition(sample, k)[k])


def image_threshold(sample: np.ndarray, floor: float, params: PhaseParams) -> float:
    """One image's threshold of §3.1.2: 20 % of its maximum, at least ``floor``."""
    return max(params.image_threshold * _top(sample, params.confidence_rule, params.percentile),
               floor)


def sum_threshold(sample_left: np.ndarray, sample_right: np.ndarray, thr_left: float,
                  thr_right: float, params: PhaseParams) -> float:
    """40 % of the maximum of the summed magnitudes, each set to zero below its threshold."""
    kept = (cv2.threshold(sample_left, thr_left, 0, cv2.THRESH_TOZERO)[1]
            + cv2.threshold(sample_right, thr_right, 0, cv2.THRESH_TOZERO)[1])
    return params.sum_threshold * _top(kept.ravel(), params.confidence_rule, params.percentile)


def confidence_thresholds(mag_left: np.ndarray, mag_right: np.ndarray, *, floor: float = 0.0,
                          params: PhaseParams = DEFAULT_PARAMS) -> tuple[float, float, float]:
    """The three thresholds of §3.1.2: each image's (20 % of its maximum, at least
    ``floor``) and the sum's (40 % of the maximum of the thresholded sum)."""
    rule = params.confidence_rule
    s_l = _sample(mag_left, rule)
    s_r = _sample(mag_right, rule)
    thr_l, thr_r = image_threshold(s_l, floor, params), image_threshold(s_r, floor, params)
    return thr_l, thr_r, sum_threshold(s_l, s_r, thr_l, thr_r, params)


def apply_confidence(mag_left: np.ndarray, mag_right: np.ndarray,
                     thresholds: tuple[float, float, float]) -> np.ndarray:
    thr_l, thr_r, thr_sum = thresholds
    kept_l = cv2.threshold(mag_left, thr_l, 0, cv2.THRESH_TOZERO)[1]
    kept_r = cv2.threshold(mag_right, thr_r, 0, cv2.THRESH_TOZERO)[1]
    return (kept_l > 0) & (kept_r > 0) & (kept_l + kept_r >= thr_sum)


def confidence_map(mag_left: np.ndarray, mag_right: np.ndarray, *, floor: float = 0.0,
                   params: PhaseParams = DEFAULT_PARAMS) -> np.ndarray:
    """§3.1.2: each magnitude over 20 % of its maximum (the rest set to zero), then
    their sum over 40 % of its maximum. ``floor`` is an absolute minimum magnitude,
    so that a textureless image has no confident pixel."""
    return apply_confidence(mag_left, mag_right, confidence_thresholds(
        mag_left, mag_right, floor=floor, params=params))


@dataclass
class _Left:
    """What a level's passes need of the left image, which does not change between
    them: its phases, its magnitude threshold, where it can be measured at all
    (magnitude over its threshold, a local frequency in the filter's band, away from
    the border, where the filter sees reflected content instead of the scene), and the
    band the right image's local frequency must lie in to match it."""

    phased: _Phased
    sample: np.ndarray          # magnitude values the 'maximum' is taken over
    threshold: float
    kept_sample: np.ndarray     # the sample, 0 below the threshold
    ok: np.ndarray              # bool
    advance_f: np.ndarray       # float32 copy of phased.advance
    band_low: np.ndarray | None     # int16: the right image's advance must be within
    band_high: np.ndarray | None    # [band_low, band_high] (local-frequency model)

    @classmethod
    def build(cls, phased: _Phased, threshold: float, sample: np.ndarray,
              params: PhaseParams) -> "_Left":
        ok = phased.magnitude > threshold
        ok &= _interior(ok.shape, params.filter.size // 2, params.row_step)
        band_low = band_high = None
        if params.model == "local":
            low = _low_advance(params)
            ok &= phased.advance > low
            # The right image's local frequency must be in the filter's band too, and
            # differ from the left's by no more than the filter's bandwidth allows (a
            # singularity otherwise). cv2 saturates: a bound past the int16 range is
            # no bound, as it should be. Where the left image cannot be measured the
            # band is empty (band_high 0 < band_low), so the band tests that too.
            mismatch = _max_mismatch(params)
            band_low = cv2.max(cv2.subtract(phased.advance, mismatch), low + 1)
            band_high = cv2.add(phased.advance, mismatch, mask=ok.view(np.uint8))
        kept = cv2.threshold(sample, threshold, 0, cv2.THRESH_TOZERO)[1] if sample.size \
            else sample
        return cls(phased, sample, threshold, kept, ok, phased.advance.astype(np.float32),
                   band_low, band_high)


def _low_advance(params: PhaseParams) -> int:
    # Below half the tuning frequency (outside the filter's one-octave band) the
    # division by w_bar inflates the estimate: a singularity, like a negative frequency.
    return int(2 * params.min_frequency * params.filter.omega * _PHASE_UNITS)


def _max_mismatch(params: PhaseParams) -> int:
    return int(2 * params.max_frequency_mismatch * params.filter.omega * _PHASE_UNITS)


def _measure(left: _Left, right: _Phased, thr_right: float, thr_sum: float,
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
        d *= 1.0 / (params.filter.omega * _PHASE_UNITS)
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
    """True where ``_clear_border`` leaves a mask of ``shape`` alone."""
    mask = np.ones(shape, bool)
    _clear_border(mask, replace(DEFAULT_PARAMS, row_step=row_step), reach)
    mask.flags.writeable = False
    return mask


def _clear_border(mask: np.ndarray, params: PhaseParams, reach: int | None = None) -> None:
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


def _left_level(phased: _Phased, floor: float, params: PhaseParams) -> _Left:
    sample = _sample(phased.magnitude, params.confidence_rule)
    return _Left.build(phased, image_threshold(sample, floor, params), sample, params)


def _right_thresholds(left: _Left, right: _Phased, floor: float,
                      params: PhaseParams) -> tuple[float, float]:
    """The right image's threshold and the sum's (as ``sum_threshold``)."""
    sample = _sample(right.magnitude, params.confidence_rule)
    thr_r = image_threshold(sample, floor, params)
    kept = left.kept_sample + cv2.threshold(sample, thr_r, 0, cv2.THRESH_TOZERO)[1]
    return thr_r, params.sum_threshold * _top(kept.ravel(), params.confidence_rule,
                                              params.percentile)


def level_maps(left: np.ndarray, right: np.ndarray, level: int, floor: float,
               params: PhaseParams = DEFAULT_PARAMS) -> LevelMaps:
    """Everything one level sees at full resolution, without warping (for figures)."""
    full = replace(params, row_step=1)
    left_level = _left_level(_phased(*_polar_response(left, full)), floor, full)
    pr = _phased(*_polar_response(right, full))
    d, reliable = _measure(left_level, pr, *_right_thresholds(left_level, pr, floor, full), full)
    to_rad = np.float32(1.0 / _PHASE_UNITS)
    pl = left_level.phased
    return LevelMaps(level, left, right, pl.magnitude, pr.magnitude,
                     pl.phase.astype(np.float32) * to_rad, pr.phase.astype(np.float32) * to_rad,
                     reliable, np.where(reliable, d, 0).astype(np.float32) * 2 ** level)


# ---- coarse to fine ------------------------------------------------------------------------
@lru_cache(maxsize=32)
def _grid(shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    h, w = shape
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    return xs, ys


def _fill(d: np.ndarray, reliable: np.ndarray, fallback: np.ndarray, limit: float,
          k: int = 5) -> np.ndarray:
    """The estimate handed to the next pass or level: ``d`` where reliable, the holes
    filled from reliable neighbours (normalised convolution) or, where none is near,
    from ``fallback`` (the previous estimate); then a 5x5 median removes the outliers
    that passed the reliability tests. ``limit``: no estimate lies beyond +-limit."""
    weight = reliable.astype(np.float32)
    num = cv2.blur(d * weight, (k, k), borderType=cv2.BORDER_REFLECT_101)
    den = cv2.blur(weight, (k, k), borderType=cv2.BORDER_REFLECT_101)
    filled = cv2.divide(num, den)   # NaN where den is 0: the fallback replaces it next
    # cv2.copyTo: np.copyto with where= is 20 times slower on a scattered mask.
    cv2.copyTo(fallback, (den < 0.5 / (k * k)).view(np.uint8), filled)
    cv2.copyTo(d, reliable.view(np.uint8), filled)
    return _median5(filled, limit)


def _median5(values: np.ndarray, limit: float) -> np.ndarray:
    """The 5x5 median of float32 values within +-``limit``, taken in uint16 fixed point:
    OpenCV's 5x5 median is 2.5 times faster on uint16 than on float32, and the quantum
    (limit / 32767: 0.006 of a pixel at 512x480's level 1) is far below what a level
    resolves. Values beyond the limit are clipped to it."""
    scale = 32767.0 / limit
    fixed = cv2.addWeighted(values, scale, values, 0.0, 32768.0, dtype=cv2.CV_16U)
    median = cv2.medianBlur(fixed, 5)
    return cv2.addWeighted(median, 1.0 / scale, median, 0.0, -32768.0 / scale,
                           dtype=cv2.CV_32F)


def _median(values: np.ndarray) -> float:
    """np.median without its overhead (50 us even for a handful of values)."""
    k = values.size // 2
    if values.size % 2:
        return float(np.partition(values, k)[k])
    low, high = np.partition(values, (k - 1, k))[k - 1:k + 1]
    return 0.5 * (float(low) + float(high))


def _to_rows(d: np.ndarray, reliable: np.ndarray, rows: int) -> tuple[np.ndarray, np.ndarray]:
    """From every second row (rows 0, 2, ...) back to all ``rows`` rows: a row in between
    is the mean of its neighbours, and counts as measured where either of them was; a
    last row without a neighbour below repeats the one above."""
    full = np.empty((rows, d.shape[1]), np.float32)
    marks = np.empty((rows, d.shape[1]), bool)
    full[0::2] = d
    marks[0::2] = reliable
    between = len(d) - 1
    cv2.addWeighted(d[:-1], 0.5, d[1:], 0.5, 0.0, dst=full[1::2][:between])
    np.logical_or(reliable[:-1], reliable[1:], out=marks[1::2][:between])
    if rows % 2 == 0:
        full[-1] = d[-1]
        marks[-1] = reliable[-1]
    return full, marks


def _mean_abs(image: np.ndarray) -> float:
    return cv2.norm(image, cv2.NORM_L1) / image.size


def disparity_map(left: np.ndarray, right: np.ndarray, levels: int | None = None, *,
                  params: PhaseParams = DEFAULT_PARAMS) -> tuple[np.ndarray, np.ndarray]:
    """Dense disparity (float32, full-resolution pixels, x_left - x_right) and a boolean
    confidence mask, both of the input's shape, coarse to fine over ``levels`` levels
    (default: down to about 16x15). The phase cannot tell disparities beyond
    +-3 * 2^(levels-1) px (+-96 px at 512x480), as for the paper's method; in practice
    shifts of blurred-noise planes are recovered up to about +-60 px (RMS <= 0.05 px on
    4 textures; +-70 fails on some). Raises ValueError for an unusable pair.

    Each level refines the estimate of the coarser one: the right image is warped by
    it and the residual measured (``iterations`` passes at the coarsest level,
    ``refine_iterations`` at the others). Pixels that are not confident take the
    estimate of their neighbourhood, so the map has no hole and no NaN; the mask tells
    which pixels were measured.
    """
    left_f, right_f, n = check_pair(left, right, levels, keep_uint8=True)
    floor = params.relative_floor * _mean_abs(left_f)
    with opencv_serial():
        return _coarse_to_fine(left_f, right_f, n, floor, params)


_serial_lock = threading.Lock()
_serial_users = 0
_saved_threads = 0


@contextmanager
def opencv_serial() -> Iterator[None]:
    """OpenCV single-threaded inside the block, its own setting restored when the last
    block in flight (on any thread) ends. The dense map makes ~300 OpenCV calls, most
    on small images; waking OpenCV's thread pool for each costs more than the second
    core gains (measured on 2 cores: 2.5 ms of system time a map, the map 9 % slower).
    OpenCV calls on other threads meanwhile run single-threaded too: slower, not wrong."""
    global _serial_users, _saved_threads
    with _serial_lock:
        if _serial_users == 0:
            _saved_threads = cv2.getNumThreads()
            cv2.setNumThreads(1)
        _serial_users += 1
    try:
        yield
    finally:
        with _serial_lock:
            _serial_users -= 1
            if _serial_users == 0:
                cv2.setNumThreads(_saved_threads)


def _pyramid(image: np.ndarray, n: int) -> list[np.ndarray]:
    """The pyramid the dense map works on. Of a uint8 image, the first step is made in
    uint8 (OpenCV's blur and pyrDown are 1.4 times faster on it; level 1 is rounded to
    whole grey levels, within 0.8 of the float pyramid's) and the rest in float32;
    level 0 stays the input itself."""
    if image.dtype != np.uint8 or n == 1:
        return pyramid(image, n)
    return [image] + pyramid(downsample(image).astype(np.float32), n - 1)


# ---- the second core ------------------------------------------------------------------------
# OpenCV and numpy let go of the GIL inside their calls, so a second Python thread runs
# them on the second core. The dense map gives a helper thread two large pieces of work
# that need nothing of what the calling thread is doing meanwhile: the left pyramid, while
# the right one is made, and the finest level's left side and right vertical smoothing
# (1 ms), while the level above is measured. Measured on 2 cores (headd bench vision,
# three runs each way, alternated): 512x480 maps 6.7 ms instead of 7.4-7.5. Each other
# arrangement tried was slower: work in many small pieces (every level's left side
# ahead; half of each finest-level pass) costs more in hand-overs of the GIL and in the
# helper's wake-ups (~35 us each here) than it gains, and the second finest level ahead
# overlaps levels whose work is mostly Python.
_LEVELS_AHEAD = 1     # finest levels whose sides are made on the helper, one level ahead
# Smaller maps stay on one thread: measured with the helper, 64x64 and 128x128 maps were
# up to 20 % slower, a 256x240 one 17 % faster in one run and 13 % slower in another.
_HELPER_MIN_PIXELS = 100_000

_helper_lock = threading.Lock()
_helper: ThreadPoolExecutor | None = None
_on_this_thread = threading.local()


def _mark_helper() -> None:
    _on_this_thread.is_helper = True


def _helper_thread() -> ThreadPoolExecutor:
    global _helper
    with _helper_lock:
        if _helper is None:
            _helper = ThreadPoolExecutor(max_workers=1, thread_name_prefix="headd-vision",
                                         initializer=_mark_helper)
        return _helper


def _on_helper(fn: Callable[..., _R], *args: object) -> Future[_R]:
    """``fn(*args)`` on the helper thread, or on this one where the helper cannot take
    it: on the helper itself (it would wait for itself) and once the interpreter is
    shutting down (concurrent.futures then refuses new work, but a thread that has not
    ended yet may still make maps)."""
    if not getattr(_on_this_thread, "is_helper", False):
        try:
            return _helper_thread().submit(fn, *args)
        except RuntimeError:
            pass
    done: Future[_R] = Future()
    try:
        done.set_result(fn(*args))
    except Exception as exc:
        done.set_exception(exc)
    return done


def _after_fork_in_child() -> None:
    # A forked child has the executor but not its thread: work given to it would wait
    # forever; it makes its own helper when it needs one. Nor has it the threads that
    # were inside opencv_serial(): OpenCV gets its own setting back, and the locks start
    # free (a fork while another thread held one would leave it held for good).
    global _helper, _helper_lock, _serial_lock, _serial_users
    _helper = None
    _helper_lock = threading.Lock()
    _serial_lock = threading.Lock()
    if _serial_users:
        _serial_users = 0
        cv2.setNumThreads(_saved_threads)


os.register_at_fork(after_in_child=_after_fork_in_child)


@dataclass
class _Scratch:
    """Arrays for one level's filtering: the vertically smoothed image (all rows), the
    real and imaginary response and its polar form (on the row grid). The calling thread
    allocates the largest arrays the helper fills: what a second thread allocates comes
    from its own malloc arena, which glibc gave back to the system between maps in one
    arrangement measured here (page faults on every map, the map 20 % slower). (The
    smaller ones, the left pyramid and the left side's masks, the helper allocates.)"""

    smooth: np.ndarray
    re: np.ndarray
    im: np.ndarray
    magnitude: np.ndarray
    angle: np.ndarray

    @classmethod
    def new(cls, shape: tuple[int, int], row_step: int) -> "_Scratch":
        rows, width = -(-shape[0] // row_step), shape[1]
        return cls(np.empty(shape, np.float32),
                   *(np.empty((rows, width), np.float32) for _ in range(4)))


def _polar_response(image: np.ndarray, params: PhaseParams,
                    scratch: _Scratch | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The filter's response on every ``row_step``-th row, as magnitude and angle."""
    filt = params.filter
    smooth = filt.smooth_vertical(image, params.row_step,
                                  out=scratch.smooth if scratch else None)
    re, im = filt.respond_horizontal(smooth, out=(scratch.re, scratch.im) if scratch else None)
    if scratch is None:
        return cv2.cartToPolar(re, im)
    return cv2.cartToPolar(re, im, scratch.magnitude, scratch.angle)


def _level_sides(left: np.ndarray, right: np.ndarray, floor: float, params: PhaseParams,
                 scratch: tuple[_Scratch, np.ndarray] | None = None
                 ) -> tuple[_Left, np.ndarray]:
    """What one level needs before any warp: the left image's side and the right image's
    vertical smoothing. ``scratch``: arrays to filter into (see ``_Scratch``)."""
    left_scratch, right_smooth = scratch if scratch is not None else (None, None)
    left_side = _left_level(_phased(*_polar_response(left, params, left_scratch)), floor,
                            params)
    return left_side, params.filter.smooth_vertical(right, params.row_step, out=right_smooth)


def _pyramids(left: np.ndarray, right: np.ndarray, n: int,
              helped: bool) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Both images' pyramids (``_pyramid``), the left one made on the helper thread
    if ``helped``."""
    if n == 1 or not helped:
        return _pyramid(left, n), _pyramid(right, n)
    left_pyramid = _on_helper(_pyramid, left, n)
    try:
        right_pyramid = _pyramid(right, n)
    except BaseException:
        left_pyramid.exception()      # waited for, but this thread's error is the one raised
        raise
    return left_pyramid.result(), right_pyramid


def _coarse_to_fine(left_f: np.ndarray, right_f: np.ndarray, n: int, floor: float,
                    params: PhaseParams) -> tuple[np.ndarray, np.ndarray]:
    helped = left_f.size >= _HELPER_MIN_PIXELS
    pyr_l, pyr_r = _pyramids(left_f, right_f, n, helped)
    ahead: dict[int, Future[tuple[_Left, np.ndarray]]] = {}
    try:
        return _levels(left_f, pyr_l, pyr_r, n, floor, params, helped, ahead)
    finally:
        for pending in ahead.values():     # left when this thread failed: not wanted now
            pending.cancel()


def _levels(left_f: np.ndarray, pyr_l: list[np.ndarray], pyr_r: list[np.ndarray], n: int,
            floor: float, params: PhaseParams, helped: bool,
            ahead: dict[int, Future[tuple[_Left, np.ndarray]]]
            ) -> tuple[np.ndarray, np.ndarray]:
    """The coarse-to-fine descent over the pyramids; ``ahead`` holds the levels whose
    sides the helper is making."""
    step = params.row_step
    filt = params.filter
    reach = filt.size // 2
    d = np.zeros((-(-pyr_r[-1].shape[0] // step), pyr_r[-1].shape[1]), np.float32)
    for level in range(n - 1, -1, -1):
        finer = level - 1
        if helped and 0 <= finer < _LEVELS_AHEAD:
            # The next level's sides need nothing of this one's: on the helper meanwhile.
            shape = pyr_l[finer].shape
            scratch = (_Scratch.new(shape, step), np.empty(shape, np.float32))
            ahead[finer] = _on_helper(_level_sides, pyr_l[finer], pyr_r[finer], floor,
                                      params, scratch)
        if level in ahead:
            left_level, smooth_r = ahead.pop(level).result()
        else:
            left_level, smooth_r = _level_sides(pyr_l[level], pyr_r[level], floor, params)
        rows, width = smooth_r.shape
        xs, ys = _grid((rows, width))
        if d.shape != (rows, width):
            d *= 2.0        # into this level's pixels: on the coarser grid, 4 times smaller
            d = cv2.resize(d, (width, rows), interpolation=cv2.INTER_LINEAR)
        # Beyond what the levels above can hand down (+-3 of their pixels each, +-6 where
        # the local frequency is low), in this level's pixels.
        limit = 12.0 * 2 ** (n - 1 - level)
        passes = params.iterations if level == n - 1 else params.refine_iterations
        for it in range(passes):
            warped = smooth_r
            source = None
            if d.any():
                source = xs - d        # the right image's column that meets left column x
                warped = cv2.remap(smooth_r, source, ys, cv2.INTER_LINEAR,
                                   borderMode=cv2.BORDER_REPLICATE)
            pr = _phased(*cv2.cartToPolar(*filt.respond_horizontal(warped)))
            refined, reliable = _measure(left_level, pr,
                                         *_right_thresholds(left_level, pr, floor, params),
                                         params)
            if source is not None:
                # A match outside the right image (less the filter's reach) was compared
                # with the replicated border, not with the scene.
                np.logical_and(reliable, cv2.inRange(source, reach, width - 1 - reach),
                               out=reliable)
            refined += d
            if level > 0 or it < passes - 1:
                if level == n - 1 and reliable.any():
                    # No coarser estimate to fall back on: unmeasured pixels (the
                    # border, textureless patches) start from the level's median.
                    d = np.full_like(d, _median(refined[reliable]))
                d = _fill(refined, reliable, d, limit)
                continue
            # The finest level: a reliable pixel that disagrees with its 3x3 neighbourhood
            # is an outlier; the others keep the estimate of the coarser level.
            reliable &= cv2.absdiff(refined, cv2.medianBlur(refined, 3)) <= params.outlier_px
            cv2.copyTo(refined, reliable.view(np.uint8), d)
            if step == 1:
                return d, reliable
            return _to_rows(d, reliable, left_f.shape[0])
    raise AssertionError("unreachable")


def center_disparity(left: np.ndarray, right: np.ndarray, level: int, *, window: int = 3,
                     params: PhaseParams = DEFAULT_PARAMS) -> float | None:
    """Dc for the vergence loop: the median of the confident disparities in the
    ``window`` x ``window`` window (3 in the paper) at the centre of ``level``
    (0 = full size), in full-resolution pixels; None when nothing there is confident.
    Computes only what that level needs: the pyramid down to it, the magnitudes for the
    confidence thresholds, and the phases in the window."""
    if isinstance(level, bool) or not isinstance(level, (int, np.integer)) or level < 0:
        raise ValueError(f"level must be a non-negative integer, not {level!r}")
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) \
            or window < 1 or window % 2 == 0:
        raise ValueError(f"window must be a positive odd integer, not {window!r}")
    left_f, right_f, _ = check_pair(left, right, level + 1)
    floor = params.relative_floor * _mean_abs(left_f)
    for _ in range(level):
        left_f, right_f = downsample(left_f), downsample(right_f)
    filt = params.filter
    mag_l = cv2.magnitude(*filt.respond(left_f, params.row_step))
    mag_r = cv2.magnitude(*filt.respond(right_f, params.row_step))
    thr_l, thr_r, thr_sum = confidence_thresholds(mag_l, mag_r, floor=floor, params=params)
    h, w = left_f.shape
    cy, cx = h // 2, w // 2
    half = window // 2
    r = half + filt.size // 2 + 1   # the window, the filter's and the derivative's reach
    ys, xs = slice(max(cy - r, 0), cy + r + 1), slice(max(cx - r, 0), cx + r + 1)
    window = replace(params, row_step=1)
    pl = _phased(*_polar_response(np.ascontiguousarray(left_f[ys, xs]), window))
    pr = _phased(*_polar_response(np.ascontiguousarray(right_f[ys, xs]), window))
    left_window = _Left.build(pl, thr_l, np.empty(0, np.float32), window)
    d, reliable = _measure(left_window, pr, thr_r, thr_sum, window)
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
    left_f, right_f, _ = check_pair(left, right, level + 1)
    floor = params.relative_floor * _mean_abs(left_f)
    for _ in range(level):
        left_f, right_f = downsample(left_f), downsample(right_f)
    mag_l = cv2.magnitude(*params.filter.respond(left_f))
    mag_r = cv2.magnitude(*params.filter.respond(right_f))
    thr_l, thr_r, thr_sum = confidence_thresholds(mag_l, mag_r, floor=floor, params=params)
    energy = (cv2.threshold(mag_l, thr_l, 0, cv2.THRESH_TOZERO)[1]
              + cv2.threshold(mag_r, thr_r, 0, cv2.THRESH_TOZERO)[1])
    confident = (mag_l >= thr_l) & (mag_r >= thr_r) & (energy >= thr_sum)
    _clear_border(confident, replace(params, row_step=1))
    return energy, confident
