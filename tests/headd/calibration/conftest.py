"""One camera calibration per simulated unit for the whole session: the cameras' tests
score it, the head's tests start from it (each takes 10-18 s). Under pytest-xdist the
workers share them: the first to need a unit's makes it, the others wait for it."""

from __future__ import annotations

import fcntl
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from tests.conftest import headd


def _shared_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A directory of this run that every worker sees (each xdist worker's own basetemp
    lies in the run's)."""
    base = tmp_path_factory.getbasetemp()
    shared = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "cameras"
    shared.mkdir(exist_ok=True)
    return shared


@pytest.fixture(scope="session")
def camera_calibration(tmp_path_factory) -> Callable[[int], tuple[int, dict, dict, Path]]:
    """unit -> (unit, the summary of ``headd calibrate cameras --unit N``, ``headd sim
    truth --unit N``, the calibration file, not to be written to)."""
    shared = _shared_dir(tmp_path_factory)
    made: dict[int, Any] = {}

    def get(unit: int) -> tuple[int, dict, dict, Path]:
        if unit not in made:
            out, done = shared / f"unit{unit}.toml", shared / f"unit{unit}.json"
            with open(shared / f"unit{unit}.lock", "w") as lock:
                fcntl.flock(lock, fcntl.LOCK_EX)          # one worker makes it
                if not done.exists():
                    result = headd("calibrate", "cameras", "--unit", str(unit), "--out",
                                   str(out), "--json", timeout=300)
                    assert result.returncode == 0, result.stderr
                    truth = headd("sim", "truth", "--unit", str(unit))
                    assert truth.returncode == 0, truth.stderr
                    done.write_text(json.dumps([json.loads(result.stdout),
                                                json.loads(truth.stdout)]))
            summary, truth_json = json.loads(done.read_text())
            made[unit] = (unit, summary, truth_json, out)
        return made[unit]

    return get
