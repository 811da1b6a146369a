"""``headd bench vision --real``: the disparity measurements on the real Aloe pair of
opencv-doc (Middlebury's, with ground truth), fixated as the head fixates."""

from __future__ import annotations

import json

import numpy as np
import pytest

from headd.bench import real_vision as rv
from tests.conftest import headd


def aloe():
    if not rv.find_pairs(rv.OPENCV_SAMPLES):
        pytest.skip(f"OpenCV's Aloe pair is not in {rv.OPENCV_SAMPLES}: apt install opencv-doc")
    return rv.load(rv.OPENCV_SAMPLES)


def test_a_fixated_crop_has_zero_disparity_at_its_centre_in_the_ground_truth():
    name, left, right, truth = aloe()
    assert name == "aloe" and left.shape == truth.shape == (1110, 1282)
    fix = rv.fixations(left, right, truth, 24)
    assert len(fix) == 24
    points = np.array([f.point for f in fix])
    assert np.ptp(points[:, 0]) > 500 and np.ptp(points[:, 1]) > 450     # spread out
    assert len({tuple(p) for p in points}) == 24
    for f in fix:
        assert f.left.shape == f.right.shape == rv.CROP
        assert abs(f.truth[rv.CROP[0] // 2, rv.CROP[1] // 2]) <= 0.5     # vergence's zero
        assert f.scored.sum() > 0.5 * f.scored.size / 4


def test_the_bench_scores_headd_beside_block_matching_on_the_real_pair(tmp_path):
    aloe()
    result = headd("bench", "vision", "--real", "--fixations", "8", "--repeats", "2",
                   "--out", str(tmp_path), timeout=300)
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert out["pair"] == "aloe" and len(out["fixations"]) == 8
    for method in ("disparity_map", "stereo_bm", "stereo_sgbm"):
        s = out["own_valid"][method]
        assert 0 < s["coverage"] <= 1 and 0 < s["median_error_px"] < 2, (method, s)
    # Block matching on this textured pair: most of the centre, half a pixel median.
    assert out["own_valid"]["stereo_bm"]["coverage"] > 0.5
    curve = out["coverage_curve"]
    coverage = [c["coverage"] for c in curve]
    assert coverage == sorted(coverage, reverse=True)     # stricter thresholds keep less
    # Phase is invariant to gain and offset: neither measure of the centre moves much.
    for name in ("gain 0.8", "offset +20"):
        for measure, moved in out["photometric"][name]["moves"].items():
            assert moved["compared"] >= 1 and moved["move_px"] <= 0.1, (name, measure, moved)
    for measure in ("centre_disparity", "fixation_residual"):
        assert out["centre"][measure]["of"] == 8
    assert set(out["targets"]) >= {"coverage_at_least_30_percent",
                                   "median_error_no_worse_than_stereo_bm"}
    figure = tmp_path / "vision-real-coverage.png"
    assert figure.is_file() and f"figure: {figure}" in result.stderr


def test_a_directory_without_a_pair_is_named(tmp_path):
    result = headd("bench", "vision", "--real", str(tmp_path), timeout=60)
    assert result.returncode == 2
    assert str(tmp_path) in result.stderr and "GT.png" in result.stderr
    assert "Traceback" not in result.stderr
