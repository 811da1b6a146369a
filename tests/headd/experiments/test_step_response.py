"""Hansen & Sommer's Fig. 8, the vergence step response, in the closed simulated loop: the
loop itself and ``headd experiment step-response``."""

from __future__ import annotations

import itertools
import json

import pytest

from headd.experiments.step_response import StepSettings, step_response_run
from tests.conftest import headd


def test_levels_are_visited_coarse_to_fine():
    run = step_response_run("fast", 0.0, StepSettings(cycles=12))
    levels = run["levels"]
    first_zero = levels.index(0)
    assert levels[0] == 4
    assert all(a >= b for a, b in itertools.pairwise(levels[:first_zero + 1]))
    assert set(levels[:first_zero + 1]) == {4, 3, 2, 1, 0}


def test_the_step_response_closes_its_rig(built_rigs):
    built = built_rigs
    step_response_run("fast", 0.0, StepSettings(cycles=3))
    assert len(built) == 1
    assert not built[0].motion.is_open


def test_step_response_meets_its_targets():
    """Done-when 2 of the closed-loop issue, in the closed simulated loop."""
    settings = StepSettings(cycles=24)
    fast = step_response_run("fast", 0.0, settings)
    fast_noisy = step_response_run("fast", 0.33, settings)
    paper = step_response_run("paper", 0.0, settings)
    assert fast["cycles_to_half_px"] is not None and fast["cycles_to_half_px"] <= 5
    assert fast_noisy["cycles_to_half_px"] is not None and fast_noisy["cycles_to_half_px"] <= 8
    # The paper's preset: near zero (5 % of the step) in about ten cycles, as its Fig. 8.
    assert 7 <= paper["cycles_to_5_percent"] <= 13


def test_step_response_json(tmp_path):
    result = headd("experiment", "step-response", "--json", "--cycles", "12",
                   "--plot", str(tmp_path / "s.png"), timeout=300)
    assert result.returncode == 0, result.stderr
    runs = json.loads(result.stdout)["runs"]
    assert {(r["preset"], r["noise"]) for r in runs} == {("paper", 0.0), ("paper", 0.33),
                                                         ("fast", 0.0), ("fast", 0.33)}
    for r in runs:
        assert r["cycles_to_half_px"] is None or isinstance(r["cycles_to_half_px"], int)
        assert r["seconds_to_half_px"] is None or isinstance(r["seconds_to_half_px"], float)
    fast = next(r for r in runs if r["preset"] == "fast" and r["noise"] == 0.0)
    assert fast["seconds_to_half_px"] == pytest.approx(fast["cycles_to_half_px"] * 0.04)
