"""Interaction Range's theoretical maximum errors (its appendix) and Table II."""

from __future__ import annotations

import json
import math

import pytest

from headd.depth.error_model import (
    Tolerances,
    cue_geometry,
    disparity_error,
    familiar_size_error,
    model_tolerances,
    table_ii,
    vergence_error,
)
from headd.drivers.model import HUMANOID
from tests.conftest import headd

# Interaction Range, Table II, as published (mm): the average theoretical error of each cue
# over each range, for its head (b = 65 mm, f = 5.4 mm, r = 18.75 mm, 0.18 deg).
PUBLISHED_TABLE_II = {"near": {"vergence": 20.47, "fs": 19.54, "sd": 23.24},
                      "middle": {"vergence": 53.69, "fs": 41.18, "sd": 50.36},
                      "far": {"vergence": 102.38, "fs": 68.62, "sd": 85.5}}
# The paper prints two decimals and so does table_ii: they may differ by one in the last
# (each rounded from its own average); more is a different result.
TABLE_II_TOLERANCE_MM = 0.01


def test_table_ii_of_the_humanoid_preset_is_the_papers():
    """From the head preset, as ``headd experiment error-model --model humanoid`` computes
    it: each of the nine values within 0.01 mm of the published one."""
    table = table_ii(cue_geometry(HUMANOID), model_tolerances(HUMANOID))
    assert set(table) == set(PUBLISHED_TABLE_II)
    for rng, row in PUBLISHED_TABLE_II.items():
        for cue, published in row.items():
            assert table[rng][cue] == pytest.approx(published, abs=TABLE_II_TOLERANCE_MM), (
                rng, cue, table[rng][cue])


# The appendix's three depth equations, each z of its parameters, for a finite-difference
# check of the error bounds: eq. 1, vergence; eq. 2, stereo disparity d [px] after active
# rectification; eq. 3, familiar size, w the object's width [px] on the sensor.
def _vergence_z(p: dict[str, float]) -> float:
    return p["b"] / (2 * math.tan(p["theta"] / 2))


def _disparity_z(p: dict[str, float]) -> float:
    return p["b"] * p["f"] / (p["d"] * p["pitch"]) + p["r"] + p["f"]


def _familiar_size_z(p: dict[str, float]) -> float:
    return p["f"] * p["W"] / (p["w"] * p["pitch"]) + p["r"] + p["f"]


def _worst_case(z_of, params: dict[str, float], deltas: dict[str, float]) -> float:
    """First-order worst case, sum of |dz/dp| dp, the derivatives by central differences."""
    total = 0.0
    for name, delta in deltas.items():
        h = 1e-6 * abs(params[name])
        up, down = dict(params), dict(params)
        up[name] += h
        down[name] -= h
        total += abs((z_of(up) - z_of(down)) / (2 * h)) * delta
    return total


@pytest.mark.parametrize("z", [300.0, 500.0, 900.0, 1500.0])
def test_each_bound_is_the_first_order_worst_case_of_its_equation(z):
    g, t = cue_geometry(HUMANOID), Tolerances()
    common = {"b": g.baseline_mm, "f": g.focal_mm, "r": g.rotation_mm,
              "pitch": g.pixel_pitch_mm, "W": g.object_width_mm}
    theta = 2 * math.atan(g.baseline_mm / (2 * z))          # eq. 1 solved for the angle
    d = g.baseline_mm * g.focal_mm / ((z - g.rotation_mm - g.focal_mm) * g.pixel_pitch_mm)
    w = g.focal_mm * g.object_width_mm / ((z - g.rotation_mm - g.focal_mm) * g.pixel_pitch_mm)
    cases = [
        (vergence_error, _vergence_z, {**common, "theta": theta},
         {"b": t.baseline_mm, "theta": math.radians(t.vergence_deg)}),
        (disparity_error, _disparity_z, {**common, "d": d},
         {"b": t.baseline_mm, "f": t.focal_mm, "d": t.disparity_px, "r": t.rotation_mm}),
        (familiar_size_error, _familiar_size_z, {**common, "w": w},
         {"f": t.focal_mm, "W": t.object_width_mm, "w": t.width_px, "r": t.rotation_mm}),
    ]
    for bound, z_of, params, deltas in cases:
        assert z_of(params) == pytest.approx(z)
        assert bound(z, g, t) == pytest.approx(_worst_case(z_of, params, deltas), rel=1e-6), (
            bound.__name__)


def test_familiar_size_needs_the_two_corrections_to_the_printed_appendix():
    """As printed (dz/dW = (w - r - f) / W, no dr term) the FS row would be far off."""
    g, t = cue_geometry(HUMANOID), Tolerances()
    z = 500.0
    w = g.focal_mm * g.object_width_mm / (z - g.rotation_mm - g.focal_mm)
    printed = ((z - g.rotation_mm) / g.focal_mm * t.focal_mm
               + (w - g.rotation_mm - g.focal_mm) / g.object_width_mm * t.object_width_mm
               + (z - g.rotation_mm - g.focal_mm) ** 2 / (g.object_width_mm * g.focal_mm)
               * t.width_px * g.pixel_pitch_mm)
    assert familiar_size_error(z, g, t) - printed > 5.0


def test_error_model_command_prints_table_ii_of_the_head_model():
    # By the humanoid preset's older name, which is still taken.
    result = headd("experiment", "error-model", "--model", "seed001", "--json")
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert out == table_ii(cue_geometry(HUMANOID), model_tolerances(HUMANOID))
    assert out["middle"]["sd"] == pytest.approx(PUBLISHED_TABLE_II["middle"]["sd"],
                                                abs=TABLE_II_TOLERANCE_MM)
