"""One camera calibration per simulated unit for the whole session: the cameras' tests
score it, the head's tests start from it (each takes 10-18 s)."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from tests.conftest import headd


@pytest.fixture(scope="session")
def camera_calibration(tmp_path_factory) -> Callable[[int], tuple[int, dict, dict, Path]]:
    """unit -> (unit, the summary of ``headd calibrate cameras --unit N``, ``headd sim
    truth --unit N``, the calibration file)."""
    made: dict[int, Any] = {}

    def get(unit: int) -> tuple[int, dict, dict, Path]:
        if unit not in made:
            out = tmp_path_factory.mktemp(f"unit{unit}") / "cal.toml"
            result = headd("calibrate", "cameras", "--unit", str(unit), "--out", str(out),
                           timeout=180)
            assert result.returncode == 0, result.stderr
            truth = headd("sim", "truth", "--unit", str(unit))
            assert truth.returncode == 0, truth.stderr
            made[unit] = (unit, json.loads(result.stdout), json.loads(truth.stdout), out)
        return made[unit]

    return get
