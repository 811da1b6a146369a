"""Cue fusion: the paper's leave-one-out inverse-variance combination, and ours."""

from __future__ import annotations

import numpy as np
import pytest

from headd.depth.fusion import (
    calibrate,
    calibrated_fusion,
    fuse_correlated,
    inverse_variance,
    leave_one_out_variance,
    ours_leave_one_group_out,
    paper_fusion,
)


def test_inverse_variance_weights_and_missing_cues():
    z = np.array([[1000.0, 1100.0], [1000.0, np.nan], [np.nan, np.nan]])
    fused = inverse_variance(z, np.array([1.0, 4.0]))
    assert fused[0] == pytest.approx(0.8 * 1000 + 0.2 * 1100)
    assert fused[1] == 1000.0                 # the cue that is there
    assert np.isnan(fused[2])


def test_leave_one_out_variance_is_the_others_variance():
    rng = np.random.default_rng(3)
    e = rng.normal(0, 5, 40)
    e[[4, 17]] = np.nan
    loo = leave_one_out_variance(e)
    for i in (0, 4, 10, 39):
        others = np.delete(e, i)
        assert loo[i] == pytest.approx(np.var(others[np.isfinite(others)], ddof=1))


def test_paper_fusion_weights_each_sample_without_itself():
    rng = np.random.default_rng(4)
    truth = rng.uniform(300, 1500, 50)
    est = {"a": truth + rng.normal(0, 5, 50), "b": truth + rng.normal(0, 20, 50)}
    fused = paper_fusion(est, truth, ("a", "b"))
    i = 7
    va = np.var(np.delete(est["a"] - truth, i), ddof=1)
    vb = np.var(np.delete(est["b"] - truth, i), ddof=1)
    wa = (1 / va) / (1 / va + 1 / vb)
    assert fused[i] == pytest.approx(wa * est["a"][i] + (1 - wa) * est["b"][i])


def test_calibration_removes_a_width_scale_error_and_a_depth_offset():
    truth = np.linspace(300, 1500, 60)
    fs_like = 1.0 / (0.95 / truth + 2e-5)               # a width read 5 % large, plus offset
    cal = calibrate(fs_like, truth, "inverse-line")
    assert np.allclose(cal.apply(fs_like), truth, rtol=1e-9)
    cal = calibrate(truth - 12.0, truth, "offset")
    assert cal.d == pytest.approx(12.0)
    with pytest.raises(ValueError, match="form"):
        calibrate(truth, truth, "cubic")
    assert calibrate(truth[:3], truth[:3], "offset") is None      # too few samples


def test_a_cue_far_from_the_others_is_gated_out():
    truth = np.linspace(300, 1500, 40)
    cals = [calibrate(truth, truth, "offset")] * 3
    cals = [type(c)(c.a, c.b, c.d, 1e-5) for c in cals]             # sigma 1e-5 / mm
    row = np.array([[1000.0, 1002.0, 1400.0]])                      # the third has failed
    assert calibrated_fusion(row, cals)[0] == pytest.approx(1001.0)
    assert calibrated_fusion(row, cals, gate=1e6)[0] == pytest.approx(1134.0)


def synthetic_experiment(seed: int = 0):
    """Ten objects with a placement error each at 100 depths; a cue with noise growing as
    z^2, and one with a width scale bias (familiar size's)."""
    rng = np.random.default_rng(seed)
    depths = rng.uniform(300, 1500, 100)
    truth = np.tile(depths, 10)
    groups = np.repeat(np.arange(10), 100)
    face = truth + rng.uniform(-30, 30, 10)[groups]
    angle = face + rng.normal(0, 1, len(face)) * 8e-6 * face ** 2
    width = 1.0 / (0.96 / face + rng.normal(0, 1, len(face)) * 6e-6)
    return truth, groups, {"vergence": angle, "fs": width}


def test_ours_beats_each_cue_and_the_papers_combination():
    truth, groups, est = synthetic_experiment()
    ours = ours_leave_one_group_out(est, truth, groups, ("vergence", "fs"))
    paper = paper_fusion(est, truth, ("vergence", "fs"))

    def error(z):     # the paper's: of the mean over the objects at each position
        return np.mean([abs(z[truth == p].mean() - p) for p in np.unique(truth)])

    assert error(ours) < min(error(est["vergence"]), error(est["fs"]), error(paper))


def test_correlated_fusion_gives_no_weight_to_a_copy_with_more_noise():
    shared, own = 4.0, 3.0
    cov = np.array([[shared ** 2, shared ** 2], [shared ** 2, shared ** 2 + own ** 2]])
    z, sigma = fuse_correlated([1000.0, 1010.0], cov)
    assert z == pytest.approx(1000.0) and sigma == pytest.approx(shared)
    z, sigma = fuse_correlated([1000.0, 1010.0], np.diag([4.0, 4.0]))
    assert z == pytest.approx(1005.0) and sigma == pytest.approx(np.sqrt(2.0))
