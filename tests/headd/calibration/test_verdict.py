"""Each calibration ends with a verdict, good or redo naming why (issue 32): a board that
never reaches an image's corners, views that pin the principal point down too loosely;
the coverage as it grows in a compact line (a line a view with -v) and as a PNG."""

from __future__ import annotations

import io
import json
from pathlib import Path

import cv2
import pytest

from headd.calibration.board import Board
from headd.calibration.coverage import Coverage
from headd.calibration.simulated import from_simulator
from headd.calibration.solve import calibrate
from headd.calibration.verdict import MAX_PRINCIPAL_STD_PX, camera_verdict
from headd.drivers.model import KIEL
from tests.conftest import headd
from tests.headd.calibration.test_images import sample_dir

BOARD = Board(9, 6, 25.0)


def test_a_board_never_held_in_the_top_corners_is_redo_naming_them():
    # The simulated operator holds the board only at and right of / below the image's
    # centre (places 0.5 and 0.72 of the width and height; the script's own are 0.28,
    # 0.5, 0.72): no board reaches the top left or top right corner.
    views, size = from_simulator(0, BOARD, KIEL, lambda _: None, places=(0.5, 0.72))
    coverage = Coverage.of(views, size)
    verdict = camera_verdict(calibrate(views, BOARD, size), coverage)
    line = verdict.line()
    assert not verdict.good and line.startswith("redo: "), line
    for side in ("left", "right"):
        assert coverage.missing_corners(side)[:2] == ["top left", "top right"], line
        assert "bottom right" not in coverage.missing_corners(side)
        assert f"the {side} camera's boards never reached its image's top left" in line


def test_the_simulators_own_script_is_good(camera_calibration):
    # The session's calibration of unit 1 (224 views): every corner reached, RMS and
    # standard errors well within the bounds; the verdict is in the JSON.
    _, summary, _, _ = camera_calibration(1)
    assert summary["verdict"] == {"good": True, "redo": []}
    for side in ("left", "right"):
        assert summary["coverage"][side]["missing_corners"] == []
        assert summary["left"]["std_errors_px"]["cx"] < MAX_PRINCIPAL_STD_PX


@pytest.fixture(scope="module")
def sample_runs(tmp_path_factory) -> dict[str, object]:
    """OpenCV's 13 sample pairs calibrated twice: by default and with -v."""
    folder = sample_dir()
    out = tmp_path_factory.mktemp("sample") / "cal.toml"
    short = headd("calibrate", "cameras", "--images", str(folder), "--pattern", "9x6",
                  "--out", str(out), timeout=120)
    verbose = headd("calibrate", "cameras", "--images", str(folder), "--pattern", "9x6", "-v",
                    timeout=120)
    return {"short": short, "verbose": verbose, "out": out}


def test_opencvs_sample_pairs_are_redo_their_corners_and_principal_points_named(sample_runs):
    # Its boards stay within the middle of its 640x480 images (43 % of each covered) and
    # its principal points' standard errors are 0.43-0.48 px.
    result = sample_runs["short"]
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    assert len(lines) <= 8, result.stdout
    verdict = lines[-1]
    assert verdict.startswith("redo: "), result.stdout
    assert ("the left camera's boards never reached its image's top left, top right, "
            "bottom left and bottom right corners") in verdict
    assert "the right camera's cx standard error" in verdict
    assert "views" not in verdict                     # 13 views each: enough
    assert lines[0].startswith("left  RMS 0.18")


def test_progress_is_a_few_coverage_lines_and_a_line_a_view_with_v(sample_runs):
    short, verbose = sample_runs["short"], sample_runs["verbose"]
    said = short.stderr.strip().splitlines()
    assert not any(" board found in " in line for line in said), short.stderr
    assert len(said) <= 12, short.stderr
    assert said[-1].startswith("headd calibrate: 13 views: coverage left 13 views, ")
    assert "cells)" in said[-1]
    per_view = [line for line in verbose.stderr.splitlines() if " board found in " in line]
    assert len(per_view) == 13, verbose.stderr
    assert verbose.stdout.strip().splitlines()[-1].startswith("redo: ")


def test_the_coverage_png_is_written_beside_the_file_and_named(sample_runs):
    result, out = sample_runs["short"], sample_runs["out"]
    png = Path(out).with_name("cal.coverage.png")
    assert f"coverage image {png}" in result.stdout
    image = cv2.imread(str(png))
    assert image is not None and image.shape == (480, 2 * 640 + 8, 3)
    # The uncovered corner cells are tinted red, the covered middle grey.
    b, g, r = (int(v) for v in image[470, 10])
    assert r > b + 50 and r > g + 50
    b, g, r = (int(v) for v in image[250, 300])
    assert abs(r - b) < 10 and r > 100


def test_json_carries_the_verdict_and_its_line_ends_stderr(tmp_path):
    result = headd("calibrate", "cameras", "--images", str(sample_dir()), "--pattern", "9x6",
                   "--json", timeout=120)
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["verdict"]["good"] is False
    last = result.stderr.strip().splitlines()[-1]
    assert last == "headd calibrate: redo: " + "; ".join(summary["verdict"]["redo"])
    assert summary["coverage"]["left"]["missing_corners"] == [
        "top left", "top right", "bottom left", "bottom right"]


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_on_a_terminal_the_status_line_is_rewritten_in_place():
    from headd.cli.calibration_report import Progress

    for stream, expected in (
            (Terminal(), "\r\x1b[Kheadd calibrate: 1 views\r\x1b[Kheadd calibrate: 2 views\n"
                         "headd calibrate: good\n"),
            (io.StringIO(), "headd calibrate: 1 views\nheadd calibrate: 2 views\n"
                            "headd calibrate: good\n")):
        progress = Progress(stream)
        progress.status("1 views")
        progress.status("2 views")
        progress("good")
        assert stream.getvalue() == expected


@pytest.mark.parametrize(("residual_px", "pan_std", "baseline_std", "said"), [
    (0.05, 0.01, 0.1, None),
    (0.12, 0.01, 0.1, "the residual 0.120 px is over 0.1 px"),
    (0.05, 0.06, 0.1, "the pan zero's standard error 0.060 deg is over 0.05 deg"),
    (0.05, 0.01, 0.4, "the baseline's standard error 0.40 mm is over 0.3 mm"),
    # A degenerate fit's figures are no numbers: nothing says they are within.
    (float("nan"), 0.01, 0.1, "the residual nan px is over"),
    (0.05, float("inf"), 0.1, "the pan zero's standard error inf deg is over"),
    (0.05, 0.01, float("nan"), "the baseline's standard error nan mm is over"),
])
def test_a_head_fit_just_past_a_bound_or_not_a_number_is_redo(residual_px, pan_std,
                                                               baseline_std, said):
    from headd.calibration.headfit import HeadFit
    from headd.calibration.verdict import head_verdict
    from headd.drivers.kinematics import NOMINAL

    std = {f"zero_{a}": 0.001 for a in ("tilt", "left_vergence", "right_vergence")}
    fit = HeadFit(NOMINAL, residual_px, {**std, "zero_pan": pan_std}, 250.0, baseline_std,
                  views=24, evaluations=10)
    reasons = head_verdict(fit).reasons
    if said is None:
        assert reasons == ()
    else:
        assert len(reasons) == 1 and reasons[0].startswith(said), reasons
