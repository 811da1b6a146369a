"""The linear-unit experiment of Interaction Range on the simulator, in small."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import threading

import numpy as np
import pytest

from headd.drivers.model import HUMANOID
from headd.experiments.linear_unit import (
    METHODS,
    RANGES,
    _measure_task,
    platform_positions,
    run_linear_unit,
    running_mean,
    table_i,
)
from headd.sim.scene import rail_objects


@pytest.fixture(scope="module")
def samples():
    return run_linear_unit(positions=6, objects=3, seed=1, workers=1)


def test_every_sample_measures_its_object(samples):
    objects = rail_objects(1)
    assert len(samples) == 18
    assert sum(s.cycles > 0 for s in samples) >= 16            # the loop converged
    for s in samples:
        face = s.platform_mm + objects[s.object_index].placement_error_mm
        for cue in ("vergence", "sd", "fs", "static_bm"):
            z = s.estimates[cue]
            assert z is not None and abs(z - face) < 0.12 * face, (cue, s.to_json())


def test_the_result_does_not_depend_on_the_worker_count(samples):
    """...and the workers are not forks of this process: a fork copies its other threads'
    locks and pipes (here pytest-xdist's channel and Zenoh's runtime; a forked pool left
    a worker of the suite waiting for good)."""
    forks, counting = [], threading.Event()
    # A hook cannot be unregistered: it counts only while this test runs.
    os.register_at_fork(before=lambda: counting.is_set() and forks.append(1))
    counting.set()
    try:
        again = run_linear_unit(positions=6, objects=3, seed=1, workers=2)
    finally:
        counting.clear()
    assert [s.to_json() for s in again] == [s.to_json() for s in samples]
    assert forks == []


def test_table_i_has_a_figure_for_every_method_in_every_range(samples):
    """Six positions of three objects reach every range: each cell is a mean and a spread
    of real errors, none missing, and none beyond the 12 % of the range's far end that
    every single estimate stays within (test_every_sample_measures_its_object)."""
    table = table_i(samples)
    assert list(table) == list(RANGES)
    for name, row in table.items():
        assert list(row) == list(METHODS)
        for method, cell in row.items():
            assert set(cell) == {"mean", "std", "missing"}
            assert isinstance(cell["mean"], float) and isinstance(cell["std"], float), (
                name, method, cell)
            assert 0 <= cell["mean"] < 0.12 * RANGES[name][1], (name, method, cell)
            assert math.isfinite(cell["std"]) and cell["std"] >= 0, (name, method, cell)
            assert cell["missing"] == 0, (name, method, cell)


def test_positions_are_drawn_once_for_every_object():
    p = platform_positions(100, 0)
    assert p.min() >= 300 and p.max() <= 1500 and len(np.unique(p)) == 100
    assert np.array_equal(p, platform_positions(100, 0))


def test_running_mean_skips_gaps():
    assert np.allclose(running_mean(np.array([1.0, np.nan, 3.0]), window=3), [1.0, 2.0, 3.0])


def test_cli_prints_table_i_as_json_and_writes_the_figures(tmp_path):
    out = subprocess.run([sys.executable, "-m", "headd", "experiment", "linear-unit",
                          "--positions", "3", "--objects", "2", "--json", "--quiet",
                          "--plot-dir", str(tmp_path)], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    table = json.loads(out.stdout)
    assert set(table) == {"near", "middle", "far"}
    assert {"vergence", "fs", "sd", "vergence+fs", "sd+fs", "vergence+sd", "vergence+fs+sd",
            "ours", "static_bm"} <= set(table["near"])
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "linear-unit-cues.png", "linear-unit-fusion.png", "linear-unit-stereo.png"]


def test_cli_on_one_position_of_one_object_still_writes_every_figure(tmp_path):
    """Too few samples to train the fusion on: its curve is empty, its figure drawn."""
    out = subprocess.run([sys.executable, "-m", "headd", "experiment", "linear-unit",
                          "--positions", "1", "--objects", "1", "--quiet",
                          "--out", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "Traceback" not in out.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "linear-unit-cues.png", "linear-unit-fusion.png", "linear-unit-stereo.png"]


def test_cli_refuses_a_bad_count():
    out = subprocess.run([sys.executable, "-m", "headd", "experiment", "linear-unit",
                          "--positions", "0"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "not positive" in out.stderr


def test_a_false_lock_on_a_repeated_pattern_fails_and_keeps_the_aims_vergence():
    """Object 7 of seed 0 wears a photograph of a circuit board. At 1.48 m the loop locked
    onto its pattern 5 px off (vergence depth 1.5 m too far) and took it for converged:
    the object's colour centroids, 6.5 px apart in the two images, refuse it, and the
    vergence is the aim's (within a count of vergence, 109 mm there); on the procedural
    face the same position converges."""
    z = float(platform_positions(100, 0)[27])
    face = z + rail_objects(0)[7].placement_error_mm
    photo = _measure_task(7, 0, [z], 0, HUMANOID, 0, None, "photos")[0]
    assert photo.cycles == -1 and photo.reason.startswith("false lock"), photo.to_json()
    assert abs(photo.estimates["vergence"] - face) < 100.0, photo.to_json()
    procedural = _measure_task(7, 0, [z], 0, HUMANOID, 0, None, "procedural")[0]
    assert procedural.cycles > 0 and procedural.reason == "", procedural.to_json()
    assert abs(procedural.estimates["vergence"] - face) < 100.0, procedural.to_json()


# ---- on an imperfect unit of the humanoid head, calibrated --------------------------------
UNIT = 2


@pytest.fixture(scope="module")
def unit_calibration(tmp_path_factory):
    """Humanoid unit 2's cameras and head calibrated as docs/calibration.md says (the
    board 0.4 m ahead: at 1 m it spans a fifth of this head's wide image)."""
    from tests.conftest import headd

    tmp = tmp_path_factory.mktemp("humanoid")
    config = tmp / "humanoid.toml"
    config.write_text('[head]\nmodel = "humanoid"\n')
    cameras, head = tmp / "cameras.toml", tmp / "head.toml"
    made = headd("calibrate", "cameras", "--unit", str(UNIT), "--config", str(config),
                 "--out", str(cameras), timeout=180)
    assert made.returncode == 0, made.stderr
    made = headd("calibrate", "head", "--unit", str(UNIT), "--config", str(config),
                 "--calibration", str(cameras), "--board-distance", "400", "--out", str(head),
                 timeout=180)
    assert made.returncode == 0, made.stderr
    return head


def vergence_errors(samples):
    objects = rail_objects(1)
    return np.array([abs(s.estimates["vergence"] - s.platform_mm
                         - objects[s.object_index].placement_error_mm) for s in samples])


def test_a_calibrated_unit_measures_vergence_depth_as_the_ideal_head_does(samples,
                                                                           unit_calibration):
    # The unit's encoder zeros (up to 2 deg) put its vergence depth off by tens of cm;
    # its calibration brings it back to the ideal head's (within the encoders' 0.18 deg).
    nominal = run_linear_unit(positions=6, objects=3, seed=1, workers=1, unit=UNIT)
    calibrated = run_linear_unit(positions=6, objects=3, seed=1, workers=1, unit=UNIT,
                                 calibration=str(unit_calibration))
    assert all(s.cycles > 0 for s in calibrated)
    ideal, off, fixed = (vergence_errors(s) for s in (samples, nominal, calibrated))
    assert np.median(off) > 100.0
    assert np.median(fixed) < 2.0 * np.median(ideal) + 5.0
    # No sample worse than the ideal head's worst by more than one encoder count of
    # vergence, what a count is in depth at the rail's far end (1.5 m: 109 mm on this
    # 65 mm baseline; 6 % of 1.5 m, the bound before, was less than that).
    count_rad = math.radians(1.0 / HUMANOID.axes["left_vergence"].counts_per_deg)
    count_mm = 1500.0 ** 2 / HUMANOID.geometry.baseline_mm * count_rad
    assert fixed.max() < ideal.max() + count_mm


def test_a_calibration_of_another_head_model_is_refused(tmp_path):
    from headd.calibration.board import Board
    from headd.calibration.file import write_calibration
    from headd.calibration.solve import Calibration, CameraFit, StereoFit

    fit = CameraFit(np.array([[700.0, 0, 255.5], [0, 700.0, 239.5], [0, 0, 1]]), np.zeros(5),
                    0.1, 10)
    kiel = tmp_path / "kiel.toml"
    write_calibration(kiel, Calibration((512, 480), Board(9, 6, 25.0), fit, fit,
                                        StereoFit(np.eye(3), np.array([-250.0, 0, 0]), 0.1, 10),
                                        10, head="sim", model="kiel"))
    out = subprocess.run([sys.executable, "-m", "headd", "experiment", "linear-unit",
                          "--positions", "1", "--objects", "1", "--quiet", "--no-plot",
                          "--calibration", str(kiel)], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 2, out.stderr
    assert "'kiel'" in out.stderr and "'humanoid'" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and "Traceback" not in out.stderr
