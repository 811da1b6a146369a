"""The benches' short versions, run as a user would: each prints its figures as JSON,
beside the baseline it measures them against."""

from __future__ import annotations

import json
import shutil

import pytest

from tests.conftest import headd


def test_bench_serial_reports_rate_beside_the_line_limit():
    result = headd("bench", "serial", "--seconds", "0.5", "--baud", "115200")
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    (row,) = out["results"]
    assert row["baudrate"] == 115200 and row["reads"] > 0
    assert row["request_bytes"] == 21.0        # 20 characters and CR, one line
    assert 0 < row["fraction_of_line_limit"] <= 1.05


def test_bench_vision_reports_every_figure_beside_opencv():
    result = headd("bench", "vision", "--repeats", "2", "--rounds", "3", timeout=120)
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert set(out["center_disparity_ms"]) == {str(level) for level in range(6)}
    # the ratio over the rounds, each round's calls taken in turn
    rounds = out["disparity_map_against_stereo_bm"]["rounds"]
    assert len(rounds) == 3
    for r in rounds:
        assert r["ratio"] == pytest.approx(r["disparity_map_ms"] / r["stereo_bm_ms"], rel=0.01)
    assert out["ratios"]["disparity_map_over_stereo_bm"] == pytest.approx(
        sorted(r["ratio"] for r in rounds)[1])
    assert out["targets"]["disparity_map_no_slower_than_stereo_bm"] == (
        out["ratios"]["disparity_map_over_stereo_bm"] <= 1.0)
    # the pair has a known disparity: each method's error is reported beside its speed
    assert out["accuracy"]["disparity_map"]["rms_px"] < 0.2
    assert set(out["accuracy"]) == {"disparity_map", "stereo_bm", "stereo_sgbm"}


def test_bench_loop_reports_both_rates_and_the_paced_loop_beside_the_frame_rate_and_line():
    """Structure and arithmetic only: wall-clock rates are the bench's to report. (One
    run of the bench for both parts: each costs seconds of real time.)"""
    result = headd("bench", "loop", "--cycles", "16", "--paced-cycles", "6", "--unit", "1",
                   timeout=300)
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert out["cycles_per_s_rendering_excluded"] > out["cycles_per_s_rendering_included"] > 0
    assert set(out["ms_per_cycle_by_level_rendering_excluded"]) == {"0", "1", "2", "3", "4"}
    real = out["real_time"]
    assert real["unit"] == 1
    runs = {(r["fps"], r["line"]): r for r in real["runs"]}
    assert set(runs) == {(fps, line) for fps in (25.0, 60.0) for line in
                         ("in-process", "trc pty 38400 baud", "trc pty 115200 baud")}
    for (fps, line), r in runs.items():
        assert r["cycles"] >= 6 and r["loop_hz"] > 0 and r["camera_delivered_hz"] > 0
        assert r["loop_over_frame_rate"] == pytest.approx(r["loop_hz"] / fps, abs=0.002)
        # Below the frame rate, the run says why in figures.
        assert (r["bound_by"] is None) == r["within_5_percent"]
        # The loop's timeline: the line busy for part of the work at most, and the
        # latency from the exposure at least its part from the frame in hand.
        assert 0 <= r["overlap_ms_median"] <= r["work_ms_median"]
        assert r["line_busy_ms_median"] > 0
        total, in_loop = r["exposure_to_command_ms"], r["frame_to_command_ms"]
        assert 0 < in_loop["median"] <= total["median"] <= total["p99"]
        assert set(r["exposure_to_command_parts_ms"]) == {
            "exposure_to_frame", "frame_to_command_sent", "command_sent_to_taken"}
        assert r["frame_to_command_target_ms"] == pytest.approx(
            3.0 + r.get("line_ms_per_cycle", 0.0), abs=0.011)
        if line.startswith("trc"):
            baud = int(line.split()[2])
            # The vergence axis's position read (twice in a fixation's first cycles; its
            # full state every 0.1 s) and its move: more than #3P's 9 bytes, less than a
            # full state read and a move, 138 bytes.
            assert 15 <= r["bytes_per_cycle"] <= 100
            assert r["line_ms_per_cycle"] == pytest.approx(
                r["bytes_per_cycle"] * 10 / baud * 1e3, abs=0.01)
            assert r["frame_period_ms"] == pytest.approx(1e3 / fps, abs=0.01)


def test_bench_calibration_reports_the_remap_beside_the_plain_grab():
    result = headd("bench", "calibration", "--repeats", "3", timeout=120)
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    for key in ("grab_ms", "calibrated_grab_ms", "remap_pair_ms",
                "remap_pair_fixed_point_maps_ms", "remap_centre_patch_pair_ms",
                "undistort_point_ms", "map_init_ms"):
        assert out[key] > 0, key
    assert out["image"] == [512, 480]


def test_bench_ros2_reports_the_loop_with_images_beside_without():
    """Structure and arithmetic only: the rates are the bench's to report."""
    result = headd("bench", "ros2", "--rounds", "1", "--cycles", "12", timeout=300)
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    (r,) = out["rounds"]
    assert r["loop_hz_without"] > 0 and r["loop_hz_with"] > 0
    assert r["ratio"] == pytest.approx(r["loop_hz_with"] / r["loop_hz_without"], abs=0.002)
    # The images reached the other process as JPEGs of a 512x480 frame (tens of kB).
    assert r["images_during_the_loop"] > 0 and 10 < r["kb_per_image"] < 250
    assert out["ratio"] == r["ratio"] and out["jpeg_ms_per_image"] > 0
    assert r["images_per_s_per_camera_in_fixations"] > 0


def test_bench_bus_reports_the_cdr_path_beside_the_json():
    result = headd("bench", "bus", "--points", "40", "--seconds", "0.3", timeout=120)
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    for key in ("state_latency_paced", "state_cdr_latency_paced"):
        assert out[key]["samples"] == 40 and 0 < out[key]["median_ms"] <= out[key]["p99_ms"]


def test_bench_images_reports_the_loop_with_headds_images_beside_without():
    """Structure and arithmetic only: the rates are the bench's to report. With chromium
    here, the page open too (``--page``)."""
    page = shutil.which("chromium") is not None and shutil.which("chromedriver") is not None
    result = headd("bench", "images", "--rounds", "1", "--cycles", "12",
                   *(["--page"] if page else []), timeout=300)
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    (r,) = out["rounds"]
    assert out["page_open"] == page
    if page:        # the page showed images of both cameras while the loop ran
        assert min(r["page_images_during_the_loop"].values()) > 0
    assert r["loop_hz_without"] > 0 and r["loop_hz_with"] > 0
    assert r["ratio"] == pytest.approx(r["loop_hz_with"] / r["loop_hz_without"], abs=0.002)
    # The other process decoded each image as a JPEG of the camera's size.
    assert r["images_during_the_loop"] > 0 and r["undecodable"] == 0
    assert r["decoded_shapes"] == [[480, 512]]
    assert out["ratio"] == r["ratio"] and out["image_rate_hz"] == 5.0
