"""Combining the depth cues: Interaction Range's inverse-variance fusion (§II-D), and ours.

The paper (eq. 4-5): z = sum_i w_i z_i, w_i = (1/sigma_i^2) / sum_j (1/sigma_j^2), each
cue's variance taken from the experiment's own statistics, leave-one-out: the sample
being estimated does not inform the variances it is weighted with. One variance per cue
over the whole 300-1500 mm range, in millimetres, of errors that include each cue's
bias: but the cues' errors grow with the square of the depth, and familiar size's bias
with the depth, so a variance fitted to the far range's large errors says little about
the near range, a biased cue keeps its bias in the mean, and the paper's combination
did not beat its best single cue.

Ours, per cue, on training samples:

1. correction of the cue's bias in the form its physics gives: familiar size measures a
   width, so a segmentation bias of a fraction of a pixel is a scale error, a line in
   inverse depth (z_true = 1 / (a + b / z)); vergence and stereo measure angles and
   disparities through exact kinematics and keep only the depth offset of the setup
   (z_true = z + d: the head-to-platform distance and the objects' mean placement);
2. variance of the corrected residuals divided by z^2 (the cues' errors grow as z^2, so
   one number holds at every depth: a variance that depends on depth), each training
   object's mean residual removed first (its placement error is the object's, not the
   cue's);
3. gating: a cue further than ``gate`` of its own sigma from the weighted median of the
   corrected cues is left out, so one failed cue (a wrong segmentation, a fixation on
   the wall) cannot drag the others;

then the inverse-variance mean of the rest, with the weights of eq. 5 from the
depth-scaled variances. Training leaves out the whole object being estimated (stricter
than the paper's one sample): its own placement error, positions and segmentation
never inform its correction.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

COMBINATIONS: tuple[tuple[str, ...], ...] = (("vergence", "fs"), ("sd", "fs"),
                                             ("vergence", "sd"), ("vergence", "fs", "sd"))


def inverse_variance(estimates: np.ndarray, variances: np.ndarray) -> np.ndarray:
    """Eq. 4-5 row by row: ``estimates`` (n, k) with NaN for a missing cue, ``variances``
    (n, k) or (k,). NaN where no cue is present."""
    z = np.asarray(estimates, float)
    w = 1.0 / np.broadcast_to(np.asarray(variances, float), z.shape)
    w = np.where(np.isfinite(z) & np.isfinite(w), w, 0.0)
    total = w.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, (w * np.nan_to_num(z)).sum(axis=1) / total, np.nan)


def leave_one_out_variance(errors: np.ndarray) -> np.ndarray:
    """For each sample, the variance (ddof 1) of the other samples' finite errors."""
    e = np.asarray(errors, float)
    ok = np.isfinite(e)
    e0 = np.where(ok, e, 0.0)
    n, s1, s2 = ok.sum(), e0.sum(), (e0 * e0).sum()
    m = n - ok.astype(float)                      # others' count
    s1o, s2o = s1 - e0, s2 - e0 * e0
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(m > 1, (s2o - s1o * s1o / m) / (m - 1), np.nan)


def paper_fusion(estimates: Mapping[str, np.ndarray], truth: np.ndarray,
                 cues: Sequence[str]) -> np.ndarray:
    """The paper's combination of ``cues``: inverse-variance weights from each cue's error
    variance over all other samples (leave-one-out cross-validation)."""
    z = np.column_stack([np.asarray(estimates[c], float) for c in cues])
    var = np.column_stack([leave_one_out_variance(z[:, i] - truth) for i in range(len(cues))])
    return inverse_variance(z, var)


@dataclass(frozen=True)
class CueCalibration:
    """One cue's correction, z_true = 1 / (a + b / z_cue) + d, and ``sigma``, the spread
    of its corrected residuals divided by z^2 (1/mm)."""

    a: float
    b: float
    d: float
    sigma: float

    def apply(self, z_mm: np.ndarray) -> np.ndarray:
        with np.errstate(invalid="ignore", divide="ignore"):
            u = self.a + self.b / np.asarray(z_mm, float)
            return np.where(u > 0, 1.0 / u + self.d, np.nan)


OUTLIER_FRACTION = 0.15     # a training sample this far off in depth is a failed measurement
# The correction's form per cue (module docstring, step 1).
CUE_FORMS = {"vergence": "offset", "sd": "offset", "fs": "inverse-line"}


def calibrate(z_cue: np.ndarray, truth: np.ndarray, form: str,
              groups: np.ndarray | None = None) -> CueCalibration | None:
    """Fit one cue's correction of ``form`` ("offset" or "inverse-line") on training
    samples, and its sigma from the residuals less each group's (object's) mean. Failed
    measurements (off by more than ``OUTLIER_FRACTION`` of the depth) are left out;
    None when fewer than five remain."""
    z_cue, truth = np.asarray(z_cue, float), np.asarray(truth, float)
    with np.errstate(invalid="ignore"):
        ok = (np.isfinite(z_cue) & (z_cue > 0) & np.isfinite(truth)
              & (np.abs(z_cue - truth) <= OUTLIER_FRACTION * truth))
    if ok.sum() < 5:
        return None
    zc, zt = z_cue[ok], truth[ok]
    if form == "offset":
        cal = CueCalibration(0.0, 1.0, float(np.mean(zt - zc)), 0.0)
    elif form == "inverse-line":
        b, a = np.polyfit(1.0 / zc, 1.0 / zt, 1)
        cal = CueCalibration(float(a), float(b), 0.0, 0.0)
    else:
        raise ValueError(f"calibration form {form!r} is not one of offset, inverse-line")
    r = (cal.apply(zc) - zt) / zt ** 2
    if groups is not None:
        g = np.asarray(groups)[ok]
        for h in np.unique(g):
            r[g == h] -= np.nanmean(r[g == h])
    sigma = max(float(np.nanstd(r, ddof=1)), 1e-12)
    return CueCalibration(cal.a, cal.b, cal.d, sigma)


def calibrated_fusion(estimates: np.ndarray, calibrations: Sequence[CueCalibration | None],
                      gate: float = 3.0) -> np.ndarray:
    """Ours on (n, k) cue depths (NaN missing): each cue corrected, those further than
    ``gate`` sigma from the weighted median of the corrected cues left out, and the
    inverse-variance mean of the rest."""
    z = np.asarray(estimates, float)
    n, k = z.shape
    corrected = np.full((n, k), np.nan)
    sigma = np.full(k, np.inf)
    for i, cal in enumerate(calibrations):
        if cal is not None:
            corrected[:, i] = cal.apply(z[:, i])
            sigma[i] = cal.sigma
    out = np.full(n, np.nan)
    for row in range(n):
        idx = np.nonzero(np.isfinite(corrected[row]) & np.isfinite(sigma))[0]
        if not len(idx):
            continue
        values = corrected[row, idx]
        consensus = _weighted_median(values, 1.0 / sigma[idx] ** 2)
        # Sigmas are over z^2: the gate in mm grows with the depth like the errors do.
        near = np.abs(values - consensus) <= (gate * np.hypot(sigma[idx], sigma[idx].min())
                                              * consensus ** 2)
        idx = idx[near] if near.any() else idx[[np.argmin(sigma[idx])]]
        out[row] = inverse_variance(corrected[row, idx][None, :], sigma[idx] ** 2)[0]
    return out


def _weighted_median(values: np.ndarray, weights: np.ndarray) -> float:
    order = np.argsort(values)
    cum = np.cumsum(weights[order])
    return float(values[order][np.searchsorted(cum, 0.5 * cum[-1])])


def ours_leave_one_group_out(estimates: Mapping[str, np.ndarray], truth: np.ndarray,
                             groups: np.ndarray, cues: Sequence[str],
                             gate: float = 3.0) -> np.ndarray:
    """Our fusion of ``cues`` (names in ``CUE_FORMS``), each group (object) corrected
    with what the other groups taught."""
    z = np.column_stack([np.asarray(estimates[c], float) for c in cues])
    truth, groups = np.asarray(truth, float), np.asarray(groups)
    out = np.full(len(truth), np.nan)
    for g in np.unique(groups):
        test = groups == g
        cals = [calibrate(z[~test, i], truth[~test], CUE_FORMS[c], groups[~test])
                for i, c in enumerate(cues)]
        out[test] = calibrated_fusion(z[test], cals, gate)
    return out


def fuse_correlated(z_mm: Sequence[float], covariance: np.ndarray) -> tuple[float, float]:
    """The best linear unbiased estimate of one depth from cues with this error
    covariance (mm^2): weights C^-1 1 / 1' C^-1 1; returns (z, sigma)."""
    z = np.asarray(z_mm, float)
    c = np.asarray(covariance, float)
    try:
        w = np.linalg.lstsq(c, np.ones(len(z)), rcond=None)[0]
    except np.linalg.LinAlgError:
        w = 1.0 / np.diag(c)
    total = float(w.sum())
    if not np.isfinite(total) or total <= 0:
        best = int(np.argmin(np.diag(c)))
        return float(z[best]), float(math.sqrt(c[best, best]))
    return float(w @ z / total), float(math.sqrt(max(1.0 / total, 0.0)))
