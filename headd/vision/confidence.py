"""Where a level's phases can be trusted: the confidence rule of Hansen & Sommer §3.1.2.

A pixel is confident where both images' Gabor magnitudes pass a fraction of their
maximum (the paper's 20 %) and the sum of the two (each set to zero below its
threshold) passes a fraction of its maximum (the paper's 40 %). The "maximum" is a high
percentile by default ("robust"), because one saturated pixel empties the paper's
literal map; the literal rule is "paper". headd's fractions are 5 % and 10 %
(``PhaseParams``): on a real pair (opencv-doc's Aloe, ``headd bench vision --real``) the
paper's kept 7 % of the fixated crops' centres, and lowering them kept more *and*
better pixels (the strongest magnitudes are not the best matches there); the dense
map's match check (``vision.match``) then rejects what the magnitudes let through.
"""

from __future__ import annotations

import cv2
import numpy as np

from headd.vision.params import DEFAULT_PARAMS, ConfidenceRule, PhaseParams

_SAMPLE_SIZE = 7680   # values the robust 'maximum' is taken over, at least


def magnitude_floor(image: np.ndarray, params: PhaseParams) -> float:
    """The absolute minimum magnitude for ``image`` (``relative_floor`` x its mean
    intensity), so that a textureless image has no confident pixel."""
    return params.relative_floor * _mean_abs(image)


def _mean_abs(image: np.ndarray) -> float:
    return cv2.norm(image, cv2.NORM_L1) / image.size


def maximum_sample(values: np.ndarray, rule: ConfidenceRule) -> np.ndarray:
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


def maximum(sample: np.ndarray, rule: ConfidenceRule, percentile: float) -> float:
    """The 'maximum' of ``sample`` under ``rule``: its maximum, or its ``percentile``."""
    if rule == "paper":
        return float(sample.max())
    k = min(sample.size - 1, int(round(percentile / 100.0 * (sample.size - 1))))
    return float(np.partition(sample, k)[k])


def kept(values: np.ndarray, threshold: float) -> np.ndarray:
    """The magnitudes over ``threshold``, the others set to zero."""
    return cv2.threshold(values, threshold, 0, cv2.THRESH_TOZERO)[1]


def image_threshold(sample: np.ndarray, floor: float, params: PhaseParams) -> float:
    """One image's threshold of §3.1.2: ``image_threshold`` of its maximum (the paper's
    20 %), at least ``floor``."""
    return max(params.image_threshold
               * maximum(sample, params.confidence_rule, params.percentile), floor)


def sum_threshold(kept_left: np.ndarray, kept_right: np.ndarray,
                  params: PhaseParams) -> float:
    """``sum_threshold`` (the paper's 40 %) of the maximum of the summed magnitudes, each
    already set to zero below its
    threshold (``kept``)."""
    return params.sum_threshold * maximum((kept_left + kept_right).ravel(),
                                          params.confidence_rule, params.percentile)


def confidence_thresholds(mag_left: np.ndarray, mag_right: np.ndarray, *, floor: float = 0.0,
                          params: PhaseParams = DEFAULT_PARAMS) -> tuple[float, float, float]:
    """The three thresholds of §3.1.2: each image's (a fraction of its maximum, at least
    ``floor``) and the sum's (a fraction of the maximum of the thresholded sum)."""
    rule = params.confidence_rule
    s_l = maximum_sample(mag_left, rule)
    s_r = maximum_sample(mag_right, rule)
    thr_l, thr_r = image_threshold(s_l, floor, params), image_threshold(s_r, floor, params)
    return thr_l, thr_r, sum_threshold(kept(s_l, thr_l), kept(s_r, thr_r), params)


def apply_confidence(mag_left: np.ndarray, mag_right: np.ndarray,
                     thresholds: tuple[float, float, float]) -> np.ndarray:
    """Where both magnitudes pass their thresholds and their sum passes the sum's (bool)."""
    thr_l, thr_r, thr_sum = thresholds
    kept_l = kept(mag_left, thr_l)
    kept_r = kept(mag_right, thr_r)
    return (kept_l > 0) & (kept_r > 0) & (kept_l + kept_r >= thr_sum)


def confidence_map(mag_left: np.ndarray, mag_right: np.ndarray, *, floor: float = 0.0,
                   params: PhaseParams = DEFAULT_PARAMS) -> np.ndarray:
    """§3.1.2: each magnitude over a fraction of its maximum (the rest set to zero),
    then their sum over a fraction of its maximum. ``floor`` is an absolute minimum magnitude,
    so that a textureless image has no confident pixel."""
    return apply_confidence(mag_left, mag_right, confidence_thresholds(
        mag_left, mag_right, floor=floor, params=params))
