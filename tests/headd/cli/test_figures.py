"""The commands' pictures: in a directory of their own unless told otherwise, each path
written said, none when asked for none; written whole or not at all, and never claimed
when not."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.conftest import headd

EXPLORE = ["explore", "--scene", "plane", "--azimuth", "0:5"]
STEP = ["experiment", "step-response", "--cycles", "3"]
LINEAR_UNIT = ["experiment", "linear-unit", "--positions", "3", "--objects", "2", "--quiet"]
VISION = ["vision", "--synthetic", "3"]
LINEAR_UNIT_FILES = ["linear-unit-cues.png", "linear-unit-fusion.png", "linear-unit-stereo.png"]
# Each command that writes pictures, with and without --json: the files it writes by
# default (under headd-out/), and the label of the lines that say so.
WRITERS = [
    (EXPLORE, ["explore.png"], "polar plot"),
    (EXPLORE + ["--json"], ["explore.png"], "polar plot"),
    (STEP, ["step-response.png"], "curves"),
    (STEP + ["--json"], ["step-response.png"], "curves"),
    (LINEAR_UNIT, LINEAR_UNIT_FILES, "figure"),
    (LINEAR_UNIT + ["--json"], LINEAR_UNIT_FILES, "figure"),
]


def _said(text: str, label: str) -> list[str]:
    return [line.removeprefix(f"{label}: ") for line in text.splitlines()
            if line.startswith(f"{label}: ")]


def _files(root: Path) -> list[str]:
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())


@pytest.mark.parametrize("args,names,label", WRITERS)
def test_pictures_go_to_headd_out_and_every_path_written_is_said(tmp_path, args, names, label):
    """Run in an empty directory: nothing lands in it but headd-out/, and each file there
    is named on stdout beside a table, on stderr when stdout is JSON (which stays JSON)."""
    result = headd(*args, cwd=tmp_path, timeout=120)
    assert result.returncode == 0, result.stderr
    assert [p.name for p in tmp_path.iterdir()] == ["headd-out"]
    assert _files(tmp_path) == [f"headd-out/{name}" for name in names]
    json_output = "--json" in args
    said = _said(result.stderr if json_output else result.stdout, label)
    assert sorted(said) == [f"headd-out/{name}" for name in names]
    assert _said(result.stdout if json_output else result.stderr, label) == []
    if json_output:
        json.loads(result.stdout)


def test_vision_writes_into_headd_out_vision_and_says_each_file_on_stderr(tmp_path):
    result = headd(*VISION, cwd=tmp_path, timeout=120)
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert out["out"] == "headd-out/vision"
    assert _files(tmp_path) == sorted(f"headd-out/vision/{name}" for name in out["files"])
    assert sorted(_said(result.stderr, "figure")) == sorted(
        f"headd-out/vision/{name}" for name in out["files"])


@pytest.mark.parametrize("args,names", [
    (EXPLORE, ["explore.png"]), (STEP, ["step-response.png"]), (LINEAR_UNIT, LINEAR_UNIT_FILES)])
def test_out_dir_is_made_and_used(tmp_path, args, names):
    out = tmp_path / "a" / "b"
    result = headd(*args, "--out", str(out), cwd=tmp_path, timeout=120)
    assert result.returncode == 0, result.stderr
    assert _files(tmp_path) == [f"a/b/{name}" for name in names]


@pytest.mark.parametrize("args,label", [
    (EXPLORE + ["--no-plot"], "polar plot"), (EXPLORE + ["--plot", "none"], "polar plot"),
    (EXPLORE + ["--json", "--no-plot"], "polar plot"), (STEP + ["--no-plot"], "curves"),
    (STEP + ["--plot", "none"], "curves"), (LINEAR_UNIT + ["--no-plot"], "figure"),
    (LINEAR_UNIT + ["--plot-dir", "none"], "figure")])
def test_no_plot_writes_nothing_and_says_nothing(tmp_path, args, label):
    result = headd(*args, cwd=tmp_path, timeout=120)
    assert result.returncode == 0, result.stderr
    assert list(tmp_path.iterdir()) == []
    assert _said(result.stdout + result.stderr, label) == []
    if "--json" in args:
        assert json.loads(result.stdout)["plot"] is None


@pytest.mark.parametrize("command,default", [
    (["explore"], "headd-out"), (["experiment", "step-response"], "headd-out"),
    (["experiment", "linear-unit"], "headd-out"), (["vision"], "headd-out/vision")])
def test_help_says_where_the_pictures_go(command, default):
    result = headd(*command, "--help")
    assert result.returncode == 0
    text = " ".join(result.stdout.split())
    assert f"--out DIR directory for the PNGs, made if missing (default: {default})" in text
    if command != ["vision"]:
        assert "--no-plot" in text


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
    (EXPLORE + ["--out", "{out}/figures"], "explore"),
    (STEP + ["--json", "--out", "{out}/figures"], "experiment step-response"),
    (LINEAR_UNIT + ["--out", "{out}/figures"], "experiment linear-unit"),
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
    for label in ("polar plot", "curves", "figure"):
        assert _said(result.stdout + result.stderr, label) == []
    if "--json" in args:
        assert json.loads(result.stdout)["plot"] is None
    assert [p.name for p in tmp_path.iterdir()] == ["plain-file"]
