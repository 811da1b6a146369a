"""Interaction Range's theoretical maximum errors (its appendix) and Table II."""

from __future__ import annotations

import json

import pytest

from headd.drivers.model import HUMANOID
from headd.depth.error_model import (CueGeometry, Tolerances, familiar_size_error, table_ii)
from tests.conftest import headd

HUMANOID_GEOMETRY = CueGeometry(baseline_mm=65.0, focal_mm=5.4, rotation_mm=18.75,
                               pixel_pitch_mm=0.0176)
TABLE_II = {"near": {"vergence": 20.47, "fs": 19.54, "sd": 23.24},
            "middle": {"vergence": 53.69, "fs": 41.18, "sd": 50.36},
            "far": {"vergence": 102.38, "fs": 68.62, "sd": 85.5}}


def test_table_ii_of_seed_001():
    table = table_ii(HUMANOID_GEOMETRY)
    for rng, row in TABLE_II.items():
        assert table[rng]["vergence"] == pytest.approx(row["vergence"], abs=0.05)
        assert table[rng]["sd"] == pytest.approx(row["sd"], rel=0.02)
        assert table[rng]["fs"] == pytest.approx(row["fs"], abs=0.05)


def test_familiar_size_needs_the_two_corrections_to_the_printed_appendix():
    """As printed (dz/dW = (w - r - f) / W, no dr term) the FS row would be far off."""
    g, t = HUMANOID_GEOMETRY, Tolerances()
    z = 500.0
    w = g.focal_mm * g.object_width_mm / (z - g.rotation_mm - g.focal_mm)
    printed = ((z - g.rotation_mm) / g.focal_mm * t.focal_mm
               + (w - g.rotation_mm - g.focal_mm) / g.object_width_mm * t.object_width_mm
               + (z - g.rotation_mm - g.focal_mm) ** 2 / (g.object_width_mm * g.focal_mm)
               * t.width_px * g.pixel_pitch_mm)
    assert familiar_size_error(z, g, t) - printed > 5.0


def test_error_model_command_reads_the_head_model():
    result = headd("experiment", "error-model", "--model", "seed001", "--json")
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert set(out) == {"near", "middle", "far"}
    assert out["middle"]["vergence"] == pytest.approx(53.69, abs=0.05)
    assert HUMANOID.geometry.optical_offset_mm == pytest.approx(18.75 + 5.4)
