"""The dense disparity map, coarse to fine over the pyramid (Hansen & Sommer §3.2).

Disparities are in full-resolution pixels, x_left - x_right (``headd.vision.phase``).
Each level warps the right image by the coarser estimate and measures the residual;
holes are filled from measured neighbours and a median removes outliers before the
estimate goes down a level.

Three things keep it fast without changing what it computes in substance: a helper
thread makes the left pyramid and, a level ahead, the finest level's left side and
right vertical smoothing on the second core where that was measured to pay (see "the
second core" below; the map is bit for bit the one a single thread makes), the phases
are int16, and after the filter's vertical Gaussian every second row is enough
(``headd.vision.phase``); the rows in between are interpolated. Besides: OpenCV runs
single-threaded while the dense map runs (``concurrency.opencv_serial``), glibc keeps
the memory a map frees for the next (``concurrency.keep_freed_memory``), a uint8 pair's
first pyramid step is made in uint8 (``_pyramid``), and masks, medians and copies use
whichever of numpy and OpenCV is faster for them (each choice measured; the comments
say by how much).
"""

from __future__ import annotations

from contextlib import nullcontext
from functools import lru_cache

import cv2
import numpy as np

from headd.vision.concurrency import HELPER_CHOICE, HelperJob, keep_freed_memory, opencv_serial
from headd.vision.confidence import magnitude_floor, maximum
from headd.vision.consistency import carried_across, consistent, smoothed
from headd.vision.match import matched
from headd.vision.pair import check_pair
from headd.vision.params import DEFAULT_PARAMS, PhaseParams
from headd.vision.phase import LeftSide, Scratch, level_sides, measure, phased, right_thresholds
from headd.vision.pyramid import downsample, pyramid
from headd.vision.spans import fill_flat_spans

Sides = tuple[LeftSide, np.ndarray]     # a level's left side, the right vertical smoothing

# ---- the second core ------------------------------------------------------------------------
# The dense map gives the helper thread two large pieces of work that need nothing of
# what the calling thread is doing meanwhile: the left pyramid, while the right one is
# made, and the finest level's left side and right vertical smoothing (1 ms), while the
# level above is measured. Measured on 2 cores (headd bench vision, three runs each way,
# alternated): 512x480 maps 6.7 ms instead of 7.4-7.5. Each other arrangement tried was
# slower: work in many small pieces (every level's left side ahead; half of each
# finest-level pass) costs more in hand-overs of the GIL and in the helper's wake-ups
# (~35 us each here) than it gains, and the second finest level ahead overlaps levels
# whose work is mostly Python; so were the right image's map and the match check on the
# helper besides (measured at load 12-18 on 2 cores, where each hand-over waits).
# Whether the helper pays at all depends on whether the second core is free: measured
# on the maps themselves (``concurrency.HelperChoice``), the faster way taken; and a job
# the helper has not started when it is wanted is made on this thread (``HelperJob``).
_LEVELS_AHEAD = 1     # finest levels whose sides are made on the helper, one level ahead
# Smaller maps stay on one thread: measured with the helper, 64x64 and 128x128 maps were
# up to 20 % slower, a 256x240 one 17 % faster in one run and 13 % slower in another.
_HELPER_MIN_PIXELS = 100_000
# The left-right check compares the finest map with the right image's map one level up:
# a quarter of the pixels, and on the tuning set as good a check (docs/vision.md).
CHECKED_LEVEL = 1
SHALLOW_LEVELS = 3    # the retry's descent: +-24 px, more than a fixated crop needs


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
    which pixels are valid: measured, and kept by the finest level's checks, or in a
    flat span filled between such pixels (``_mended``).

    With the default levels, a map left with under ``retry_valid_below`` of its pixels
    valid is made again over ``SHALLOW_LEVELS`` levels, and the one with more valid
    pixels is returned: a repeated pattern (a chessboard) aliases at the coarsest
    levels, whose wrong period every finer level then keeps, and the checks reject.
    """
    left_f, right_f, n = check_pair(left, right, levels, keep_uint8=True)
    floor = magnitude_floor(left_f, params)
    keep_freed_memory()
    with opencv_serial():
        d, valid = _coarse_to_fine(left_f, right_f, n, floor, params)
        if levels is None and n > SHALLOW_LEVELS \
                and np.count_nonzero(valid) < params.retry_valid_below * valid.size:
            shallow = _coarse_to_fine(left_f, right_f, SHALLOW_LEVELS, floor, params)
            if np.count_nonzero(shallow[1]) > np.count_nonzero(valid):
                return shallow
        return d, valid


def _pyramid(image: np.ndarray, n: int) -> list[np.ndarray]:
    """The pyramid the dense map works on. Of a uint8 image, the first step is made in
    uint8 (OpenCV's blur and pyrDown are 1.4 times faster on it; level 1 is rounded to
    whole grey levels, within 0.8 of the float pyramid's) and the rest in float32;
    level 0 stays the input itself."""
    if image.dtype != np.uint8 or n == 1:
        return pyramid(image, n)
    return [image] + pyramid(downsample(image).astype(np.float32), n - 1)


def _pyramids(left: np.ndarray, right: np.ndarray, n: int,
              helped: bool) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Both images' pyramids (``_pyramid``), the left one made on the helper thread
    if ``helped``."""
    if n == 1 or not helped:
        return _pyramid(left, n), _pyramid(right, n)
    left_pyramid = HelperJob(_pyramid, left, n)
    try:
        right_pyramid = _pyramid(right, n)
    except BaseException:
        left_pyramid.cancel()         # this thread's error is the one raised
        raise
    return left_pyramid.result(), right_pyramid


def _coarse_to_fine(left_f: np.ndarray, right_f: np.ndarray, n: int, floor: float,
                    params: PhaseParams) -> tuple[np.ndarray, np.ndarray]:
    large = left_f.size >= _HELPER_MIN_PIXELS
    helped = large and HELPER_CHOICE.helper_pays()
    ahead: dict[int, HelperJob[Sides]] = {}
    with HELPER_CHOICE.timed(helped, left_f.size) if large else nullcontext():
        pyr_l, pyr_r = _pyramids(left_f, right_f, n, helped)
        try:
            return _levels(left_f, pyr_l, pyr_r, n, floor, params, helped, ahead)
        finally:
            for pending in ahead.values():     # left when this thread failed: not wanted now
                pending.cancel()


def _levels(left_f: np.ndarray, pyr_l: list[np.ndarray], pyr_r: list[np.ndarray], n: int,
            floor: float, params: PhaseParams, helped: bool,
            ahead: dict[int, HelperJob[Sides]]) -> tuple[np.ndarray, np.ndarray]:
    """The coarse-to-fine descent over the pyramids; ``ahead`` holds the levels whose
    sides the helper is making."""
    step = params.row_step
    d = np.zeros((-(-pyr_r[-1].shape[0] // step), pyr_r[-1].shape[1]), np.float32)
    reliable = None
    checked = min(CHECKED_LEVEL, n - 1) if params.consistency_px > 0 else -1
    right_map = None
    for level in range(n - 1, -1, -1):
        finer = level - 1
        if helped and 0 <= finer < _LEVELS_AHEAD:
            # The next level's sides need nothing of this one's: on the helper meanwhile.
            ahead[finer] = _sides_on_helper(pyr_l[finer], pyr_r[finer], floor, params)
        if level in ahead:
            sides = ahead.pop(level).result()
        else:
            sides = level_sides(pyr_l[level], pyr_r[level], floor, params)
        if level == checked:
            # The right image's map at this level, from the coarser estimate as the left
            # one's (_level_passes scales d in place: a copy).
            right_map = _right_map(pyr_l[level], pyr_r[level], d.copy(), floor, params)
        d, reliable = _level_passes(sides, d, level, n, floor, params)
    if reliable is None or sides is None:
        raise AssertionError("no pass at the finest level (iterations or refine_iterations 0)")
    if params.min_match > 0:
        reliable &= _matched(pyr_l[0], pyr_r[0], d, params)
    if right_map is not None:
        if right_map.shape != d.shape:       # into the finest level's pixels and grid
            right_map = cv2.resize(right_map * np.float32(2 ** checked),
                                   (d.shape[1], d.shape[0]), interpolation=cv2.INTER_LINEAR)
        reliable &= consistent(d, right_map, *_grid(d.shape), params.consistency_px)
    d, valid = _mended(sides[0], d, reliable, floor, params)
    if step == 1:
        return d, valid
    return _to_rows(d, valid, left_f.shape[0])


def _mended(left_level: LeftSide, d: np.ndarray, reliable: np.ndarray, floor: float,
            params: PhaseParams) -> tuple[np.ndarray, np.ndarray]:
    """The finest level's map with its measured pixels smoothed and its flat spans
    filled (``vision.consistency``, ``vision.spans``): the map and where it is valid, on
    the row grid."""
    d = smoothed(d, reliable, params)
    strongest = maximum(left_level.sample, params.confidence_rule, params.percentile)
    textured = left_level.phased.magnitude > max(params.fill_texture * strongest, floor)
    return fill_flat_spans(d, reliable, textured, params)


def _mirror(image: np.ndarray) -> np.ndarray:
    """``image`` mirrored left to right (cv2.flip: 0.036 ms on a 512x240 float32 array,
    where a contiguous copy of numpy's reversed view took 0.060 ms)."""
    return cv2.flip(image, 1)


def _mirrored_sides(right: np.ndarray, left: np.ndarray, floor: float,
                    params: PhaseParams) -> Sides:
    """A level's sides of the pair mirrored and swapped (the right image first):
    mirrored, the right image is the left one, and the disparity keeps its sign."""
    return level_sides(_mirror(right), _mirror(left), floor, params)


def _right_map(left: np.ndarray, right: np.ndarray, coarser: np.ndarray, floor: float,
               params: PhaseParams) -> np.ndarray:
    """The right image's map at the level of ``left`` and ``right`` (x_left - x_right
    at right-image columns, on the row grid), for the left-right check: one pass on the
    mirrored pair, started from the coarser level's estimate ``coarser`` carried across,
    as the left image's pass starts from it; where the pass measures nothing, the
    carried estimate stands. Made from the coarser level, not from the left map, so
    that a wrong lock of the left map's own pass is not carried into the right one and
    agreed with."""
    sides = _mirrored_sides(right, left, floor, params)
    rows, width = sides[1].shape
    if coarser.shape != (rows, width):
        coarser = cv2.resize(coarser * 2.0, (width, rows), interpolation=cv2.INTER_LINEAR)
    grid = _grid((rows, width))
    start = _mirror(carried_across(coarser, *grid))
    measured, ok = _warped_pass(*sides, start, grid, floor, params)
    cv2.copyTo(measured, ok.view(np.uint8), start)
    return _mirror(start)


def _sides_on_helper(left: np.ndarray, right: np.ndarray, floor: float,
                     params: PhaseParams) -> HelperJob[Sides]:
    """``level_sides`` on the helper thread, into arrays this thread allocates: what a
    second thread allocates comes from its own malloc arena, which glibc gave back to
    the system between maps in one arrangement measured here (page faults on every map,
    the map 20 % slower). (The smaller ones, the left pyramid and the left side's masks,
    the helper allocates.)"""
    shape = left.shape
    scratch = (Scratch.new(shape, params.row_step), np.empty(shape, np.float32))
    return HelperJob(level_sides, left, right, floor, params, scratch)


def _level_passes(sides: Sides, coarser: np.ndarray, level: int, n: int, floor: float,
                  params: PhaseParams) -> tuple[np.ndarray, np.ndarray | None]:
    """One level's passes from the coarser level's estimate (it is scaled in place):
    the estimate for the next level, or at the finest level the map (on its row grid)
    and where it was measured; None for that above the finest level."""
    left_level, smooth_r = sides
    rows, width = smooth_r.shape
    d = coarser
    if d.shape != (rows, width):
        d *= 2.0        # into this level's pixels: on the coarser grid, 4 times smaller
        d = cv2.resize(d, (width, rows), interpolation=cv2.INTER_LINEAR)
    grid = _grid((rows, width))
    # Beyond what the levels above can hand down (+-3 of their pixels each, +-6 where
    # the local frequency is low), in this level's pixels.
    limit = 12.0 * 2 ** (n - 1 - level)
    passes = params.iterations if level == n - 1 else params.refine_iterations
    for it in range(passes):
        refined, reliable = _warped_pass(left_level, smooth_r, d, grid, floor, params)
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
        return d, reliable
    return d, None


def _warped_pass(left_level: LeftSide, smooth_r: np.ndarray, d: np.ndarray,
                 grid: tuple[np.ndarray, np.ndarray], floor: float,
                 params: PhaseParams) -> tuple[np.ndarray, np.ndarray]:
    """One pass: the right image warped by the estimate ``d``, the residual measured;
    the refined estimate and where it is reliable."""
    xs, ys = grid
    reach = params.filter.size // 2
    width = smooth_r.shape[1]
    warped = smooth_r
    source = None
    if d.any():
        source = xs - d        # the right image's column that meets left column x
        warped = cv2.remap(smooth_r, source, ys, cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_REPLICATE)
    pr = phased(*cv2.cartToPolar(*params.filter.respond_horizontal(warped)))
    refined, reliable = measure(left_level, pr, *right_thresholds(left_level, pr, floor, params),
                                params)
    if source is not None:
        # A match outside the right image (less the filter's reach) was compared
        # with the replicated border, not with the scene.
        np.logical_and(reliable, cv2.inRange(source, reach, width - 1 - reach), out=reliable)
    refined += d
    return refined, reliable


def _matched(left: np.ndarray, right: np.ndarray, d: np.ndarray,
             params: PhaseParams) -> np.ndarray:
    """``vision.match.matched`` on the map's row grid, the images as uint8 (a float
    pair, as the tests give, mapped by one shared affine map onto 0..255 first, its
    0.5th..99.5th percentiles to the ends, so one saturated pixel does not flatten the
    rest: the correlation does not change under one affine map of both images)."""
    step = params.row_step
    pair = [np.ascontiguousarray(image[::step]) for image in (left, right)]
    if pair[0].dtype != np.uint8 or pair[1].dtype != np.uint8:
        sample = np.concatenate([p[::4, ::4].ravel() for p in pair]).astype(np.float32)
        lo, hi = (float(v) for v in np.percentile(sample, (0.5, 99.5)))
        scale = 255.0 / (hi - lo) if hi > lo else 0.0
        pair = [cv2.convertScaleAbs(p.astype(np.float32), alpha=scale, beta=-lo * scale)
                for p in pair]
    return matched(pair[0], pair[1], d, params)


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
