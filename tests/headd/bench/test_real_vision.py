"""``headd bench vision --real``: the disparity measurements on the real Aloe pair of
opencv-doc (Middlebury's, with ground truth), fixated as the head fixates."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from headd.bench import real_vision as rv
from tests.conftest import headd


def aloe() -> rv.Pair:
    found = rv.find_pairs(rv.OPENCV_SAMPLES)
    if not found:
        pytest.skip(f"OpenCV's Aloe pair is not in {rv.OPENCV_SAMPLES}: apt install opencv-doc")
    return rv.middlebury_pair(*found[0])


def test_a_fixated_crop_has_zero_disparity_at_its_centre_in_the_ground_truth():
    pair = aloe()
    assert pair.name == "aloe" and pair.left.shape == pair.truth.shape == (1110, 1282)
    fix = rv.fixations(pair, 24)
    assert len(fix) == 24
    points = np.array([f.point for f in fix])
    assert np.ptp(points[:, 0]) > 500 and np.ptp(points[:, 1]) > 450     # spread out
    assert len({tuple(p) for p in points}) == 24
    for f in fix:
        assert f.left.shape == f.right.shape == rv.CROP
        assert abs(f.truth[rv.CROP[0] // 2, rv.CROP[1] // 2]) <= 0.5     # vergence's zero
        assert f.scored.sum() > 0
        assert np.abs(f.truth[f.scored]).max() <= rv.SCORED_PX
    # Scored: the centre (a quarter of the crop) where the residual is within 12 px.
    assert np.mean([f.scored.sum() for f in fix]) > 0.4 * rv.CROP[0] * rv.CROP[1] / 4


def test_a_drawn_residual_shifts_the_right_crop_by_what_it_takes_from_the_truth():
    fix = rv.fixations(aloe(), 6)
    rng = np.random.default_rng(3)
    drawn = [rv.drawn_residual(f, rng) for f in fix]
    centre = (rv.CROP[0] // 2, rv.CROP[1] // 2)
    residuals = [d.truth[centre] for d in drawn]
    assert all(abs(r) <= rv.DRAWN_PX for r in residuals)
    assert np.ptp(residuals) > 0.3                      # drawn, not one value
    for f, d in zip(fix, drawn, strict=True):
        shift = float(f.truth[centre] - d.truth[centre])
        assert np.allclose(f.truth - d.truth, shift, atol=1e-4)   # all the truth moves
        assert (d.left == f.left).all()
        # The image moved by that much: the two right crops' phase correlation.
        (dx, dy), _ = cv2.phaseCorrelate(np.float64(f.right[:, 64:-64]),
                                          np.float64(d.right[:, 64:-64]))
        assert abs(dx - shift) < 0.1 and abs(dy) < 0.1, (shift, dx, dy)


def test_the_tuning_and_report_sets_are_each_pairs_fixations_halved():
    fix = rv.fixations(aloe(), 48)
    tune, report = rv.split(fix, "tune"), rv.split(fix, "report")
    assert len(tune) == len(report) == 24
    points = {f.point for f in tune}
    assert not points & {f.point for f in report}
    assert points | {f.point for f in report} == {f.point for f in fix}


def test_the_bench_scores_headd_beside_block_matching_on_each_real_pair(tmp_path):
    aloe()
    result = headd("bench", "vision", "--real", "--fixations", "2", "--repeats", "2",
                   "--split", "tune", "--out", str(tmp_path), timeout=300)
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert out["split"] == "tune"
    boards = [f"board{i:02d}" for i in range(1, 15) if i != 10]
    assert list(out["pairs"]) == ["aloe", *boards] == list(out["targets"])
    for name, pair in out["pairs"].items():
        assert len(pair["fixations"]) == 2, name
        for method in ("disparity_map", "stereo_bm", "stereo_sgbm"):
            s = pair["own_valid"][method]
            assert 0 < s["coverage"] <= 1 and 0 < s["median_error_px"] < 2, (name, method, s)
        for other in ("stereo_bm", "stereo_sgbm"):
            both = pair["both_valid"][f"with_{other}"]
            assert both["disparity_map"]["coverage"] == both[other]["coverage"] > 0
        # Stricter thresholds measure fewer pixels; longer flat spans fill more (up to a
        # crop whose map is made again over fewer levels at one span and not another).
        curve = pair["coverage_curve"]
        measured = [c["coverage"] for c in curve if c["knob"] == "thresholds"]
        filled = [c["coverage"] for c in curve if c["knob"] == "fill_span"]
        assert filled[0] == measured[1], (name, curve)
        for looser, stricter in ((measured[:-1], measured[1:]), (filled[1:], filled[:-1])):
            assert all(a >= b - 0.01 for a, b in zip(looser, stricter, strict=True)), curve
        for measure in ("centre_disparity", "fixation_residual"):
            assert pair["centre"][measure]["of"] == pair["centre_drawn"][measure]["of"] == 2
        assert set(pair["targets"]) >= {"coverage_at_least_60_percent",
                                        "median_error_no_worse_than_stereo_bm"}
        figure = tmp_path / f"vision-real-coverage-{name}.png"
        assert figure.is_file() and f"figure: {figure}" in result.stderr
    # Block matching on Aloe's texture: most of the centre.
    assert out["pairs"]["aloe"]["own_valid"]["stereo_bm"]["coverage"] > 0.5
    # Phase is invariant to gain and offset: neither measure of the centre moves much.
    for name in ("gain 0.8", "offset +20"):
        for measure, moved in out["pairs"]["aloe"]["photometric"][name]["moves"].items():
            assert moved["compared"] >= 1 and moved["move_px"] <= 0.1, (name, measure, moved)


def test_a_directory_without_a_pair_is_named(tmp_path):
    result = headd("bench", "vision", "--real", str(tmp_path), timeout=60)
    assert result.returncode == 2
    assert str(tmp_path) in result.stderr and "GT.png" in result.stderr
    assert "Traceback" not in result.stderr


def test_saved_pairs_that_are_not_of_the_board_are_named(tmp_path):
    """A left/right pair in DIR is taken for a calibration pair: where the board is not
    in it, one line says so, nothing else runs."""
    photo = rv.OPENCV_SAMPLES / "baboon.jpg"
    if not photo.is_file():
        pytest.skip(f"{photo} is missing: apt install opencv-doc")
    for side in ("left", "right"):
        (tmp_path / f"{side}01.jpg").write_bytes(photo.read_bytes())
    result = headd("bench", "vision", "--real", str(tmp_path), "--no-plot", timeout=60)
    assert result.returncode == 2 and result.stdout == ""
    assert str(tmp_path) in result.stderr and "9x6" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr


def test_the_centre_target_is_not_measurable_against_a_truth_in_whole_pixels():
    """Aloe's truth is uint8: a perfect centre disparity is off it by 0.25 px median, so
    the 0.15 px target is None there (not met, not failed by the measure); a sub-pixel
    truth (the boards' plane) is scored."""
    from headd.vision.synthetic import shifted_pair, to_uint8

    left, right = (to_uint8(image) for image in shifted_pair(0.4, (128, 128), seed=2))
    scored = np.zeros((128, 128), bool)
    scored[32:96, 32:96] = True
    ramp = np.broadcast_to(np.arange(128, dtype=np.float32) * 0.06, (128, 128))
    whole = rv.Fixation((64, 64), left, right, np.rint(ramp - ramp[64, 64]), scored)
    plane = rv.Fixation((64, 64), left, right, ramp - ramp[64, 64] + np.float32(0.4), scored)
    rng = np.random.default_rng(0)
    dense = {"median_error_px": 0.1, "over_1px": 0.0}
    for fix, expected in ((whole, True), (plane, False)):
        for f in (fix, rv.drawn_residual(fix, rng)):
            centre = rv.centre_scores([f])
            for measure in centre.values():
                assert measure["truth_whole_px"] is expected
                assert measure["measured"] == 1
            result = {"both_valid": {"with_stereo_bm": {"disparity_map": dense,
                                                        "stereo_bm": dense}},
                      "own_valid": {"disparity_map": {"coverage": 0.7}},
                      "centre_drawn": centre, "photometric": {}}
            met = rv.targets(result)["centre_median_error_at_most_0.15_px"]
            error = centre["centre_disparity"]["median_error_px"]
            assert met is (None if expected else error <= 0.15), (expected, error)
