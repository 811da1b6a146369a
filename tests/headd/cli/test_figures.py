"""The commands' pictures: written whole or not at all, and never claimed when not."""

from __future__ import annotations

import json

import pytest

from tests.conftest import headd


# ---- figures that cannot be written (root is not stopped by chmod: a path under a file) ---
@pytest.mark.parametrize("args,command", [
    (["explore", "--scene", "plane", "--azimuth", "0:5", "--plot", "{out}/explore.png"],
     "explore"),
    (["explore", "--scene", "plane", "--azimuth", "0:5", "--json", "--plot",
      "{out}/explore.png"], "explore"),
    (["experiment", "step-response", "--cycles", "5", "--plot", "{out}/step.png"],
     "experiment step-response"),
    (["experiment", "linear-unit", "--positions", "1", "--objects", "1", "--quiet",
      "--plot-dir", "{out}/figures"], "experiment linear-unit"),
    (["vision", "--synthetic", "3", "--out", "{out}/figures"], "vision"),
])
def test_a_figure_that_cannot_be_written_fails_in_one_line_and_is_not_claimed(tmp_path, args,
                                                                            command):
    blocker = tmp_path / "plain-file"
    blocker.write_text("not a directory")
    args = [a.format(out=blocker) for a in args]
    result = headd(*args, timeout=120)
    assert result.returncode == 1
    assert "Traceback" not in result.stderr
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith(f"headd {command}: cannot ") and f"{blocker}/" in last
    assert last.endswith(": Not a directory"), last
    assert "polar plot:" not in result.stdout and "curves:" not in result.stdout
    assert "figure:" not in result.stdout
    if "--json" in args:
        assert json.loads(result.stdout)["plot"] is None
    assert [p.name for p in tmp_path.iterdir()] == ["plain-file"]
