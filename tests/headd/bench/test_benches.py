"""The benches' short versions, run as a user would: each prints its figures as JSON,
beside the baseline it measures them against."""

from __future__ import annotations

import json

import pytest

from tests.conftest import headd


def test_bench_serial_reports_rate_beside_the_line_limit():
    result = headd("bench", "serial", "--seconds", "0.5", "--baud", "115200")
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    (row,) = out["results"]
    assert row["baudrate"] == 115200 and row["reads"] > 0
    assert row["request_bytes"] == 37.0        # 36 characters and CR, one line
    assert 0 < row["fraction_of_line_limit"] <= 1.05


def test_bench_vision_reports_every_figure_beside_opencv():
    result = headd("bench", "vision", "--repeats", "2", timeout=120)
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert set(out["center_disparity_ms"]) == {str(level) for level in range(6)}
    assert out["ratios"]["disparity_map_over_stereo_bm"] == pytest.approx(
        out["disparity_map_ms"] / out["stereo_bm_ms"], rel=0.01)
    # the pair has a known disparity: each method's error is reported beside its speed
    assert out["accuracy"]["disparity_map"]["rms_px"] < 0.2
    assert set(out["accuracy"]) == {"disparity_map", "stereo_bm", "stereo_sgbm"}


def test_bench_loop_reports_both_rates():
    result = headd("bench", "loop", "--cycles", "16", timeout=300)
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert out["cycles_per_s_rendering_excluded"] > out["cycles_per_s_rendering_included"] > 0
    assert set(out["ms_per_cycle_by_level_rendering_excluded"]) == {"0", "1", "2", "3", "4"}


def test_bench_calibration_reports_the_remap_beside_the_plain_grab():
    result = headd("bench", "calibration", "--repeats", "3", timeout=120)
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    for key in ("grab_ms", "calibrated_grab_ms", "remap_pair_ms",
                "remap_pair_fixed_point_maps_ms", "remap_centre_patch_pair_ms",
                "undistort_point_ms", "map_init_ms"):
        assert out[key] > 0, key
    assert out["image"] == [512, 480]
