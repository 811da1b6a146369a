"""``headd explore --scene``: the action-perception cycle in-process, run as a user would."""

from __future__ import annotations

import json

from tests.conftest import headd


def test_explore_json_lists_points_with_truth(tmp_path):
    plot = tmp_path / "polar.png"
    result = headd("explore", "--scene", "lab", "--azimuth", "-20:10", "--json",
                   "--plot", str(plot), timeout=300)
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert out["points"], out["outcome"]
    for p in out["points"]:
        assert isinstance(p["azimuth_deg"], float) and isinstance(p["elevation_deg"], float)
        assert isinstance(p["z_mm"], float) and isinstance(p["z_true_mm"], float)
        assert isinstance(p["cycles"], int) and p["cycles"] > 0
        assert -21 <= p["azimuth_deg"] <= 11
    import cv2
    assert cv2.imread(str(plot)) is not None


def test_explore_prints_a_table_and_takes_a_leading_minus_range(tmp_path):
    result = headd("explore", "--scene", "plane", "--azimuth", "-5:5", "--plot", "none",
                   timeout=300)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    assert lines[0].split()[:3] == ["azimuth", "elev", "Z"]
    assert "explored:" in lines[-1]


def test_explore_of_nothing_says_so_and_fails():
    result = headd("explore", "--scene", "blank", "--azimuth", "-10:10", "--plot", "none",
                   timeout=300)
    assert result.returncode == 1
    assert "nothing measurable" in result.stdout


def test_explore_on_the_simulator_closes_its_rig(built_rigs, capsys):
    """In-process, so that the rig can be looked at after the command."""
    from headd.cli import main

    built = built_rigs
    assert main(["explore", "--scene", "plane", "--azimuth", "0:5", "--no-plot"]) == 0
    assert "explored:" in capsys.readouterr().out
    assert len(built) == 1
    assert not built[0].motion.is_open
