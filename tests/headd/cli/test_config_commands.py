"""``headd config check|show|doc`` and the example configs, run as a user would."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from tests.conftest import ROOT, headd


def test_config_check_and_show(tmp_path):
    good = tmp_path / "good.toml"
    good.write_text('[head]\nname = "lab"\n')
    result = headd("config", "check", str(good))
    assert result.returncode == 0 and "ok" in result.stdout
    bad = tmp_path / "bad.toml"
    bad.write_text('[motion]\nbaudrate = 1200\n')
    result = headd("config", "check", str(bad))
    assert result.returncode == 2
    assert "motion.baudrate = 1200" in result.stderr and "115200" in result.stderr
    result = headd("config", "show", "--config", str(good))
    assert result.returncode == 0 and 'name = "lab"' in result.stdout


@pytest.mark.parametrize("toml,words", [
    ('[motion]\nbackend = "canbus"\n',
     'motion.backend = "canbus": allowed is one of "trc", "modbus", "sim", "replay"'),
    ('[cameras]\nscene = "beach"\n',
     'cameras.scene = "beach": allowed is one of "lab", "plane", "blank", "board"'),
])
def test_a_name_no_table_registers_is_one_line_at_check_and_at_run(tmp_path, toml, words):
    """The config holds a backend's or a scene's name; the assembly's check, which both
    commands run before anything is built, names the key, the value and the names."""
    path = tmp_path / "head.toml"
    path.write_text(toml)
    for command in (("config", "check", str(path)), ("run", "--once", "--config", str(path))):
        result = headd(*command, timeout=60)
        assert result.returncode == 2 and result.stdout == "", (command, result.stderr)
        lines = result.stderr.strip().splitlines()
        assert lines == [f"headd {command[0]}{' check' if command[0] == 'config' else ''}: "
                         f"{path}: {words}"], lines


def test_config_doc_prints_the_committed_reference():
    result = headd("config", "doc")
    assert result.returncode == 0 and result.stderr == ""
    with open(os.path.join(ROOT, "docs", "config.md"), encoding="utf-8") as f:
        assert result.stdout == f.read()
    assert "| `stall_limit_s` | number | `3.0` | a number in [0.25, 60] |" in result.stdout


def _limit_memory() -> None:
    import resource
    # Should the file be read whole after all (/dev/zero), fail soon, not take the machine.
    resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))


@pytest.mark.parametrize("kind", ["fifo", "/dev/zero", "directory", "non-utf-8", "nested"])
def test_config_check_of_what_is_no_config_file_is_one_line_and_never_hangs(kind, tmp_path):
    path = tmp_path / "head.toml"
    if kind == "fifo":
        os.mkfifo(path)                       # nobody ever writes to it
    elif kind == "directory":
        path.mkdir()
    elif kind == "non-utf-8":
        path.write_bytes(b'[head]\nname = "\xff"\n')
    elif kind == "nested":
        path.write_text("a = " + "[" * 5000 + "]" * 5000)
    else:
        path = kind
    try:
        result = subprocess.run([sys.executable, "-m", "headd", "config", "check", str(path)],
                                capture_output=True, text=True, timeout=20, cwd=ROOT,
                                preexec_fn=_limit_memory)
    except subprocess.TimeoutExpired:
        pytest.fail(f"config check of a {kind} did not end")
    assert result.returncode == 2 and result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"headd config check: {path}: "), lines


@pytest.mark.parametrize("name,words", [
    ("kiel-trc.toml", "model kiel, motion backend trc, cameras v4l2"),
    ("modbus-az.toml", "model humanoid, motion backend modbus, cameras v4l2"),
    ("unisight.toml", "head 'unisight', model kiel, motion backend sim, cameras sim"),
    ("bisight.toml", "head 'bisight', model kiel, motion backend sim, cameras sim")])
def test_example_configs_pass_config_check(name, words):
    path = os.path.join(ROOT, "configs", name)
    result = headd("config", "check", path)
    assert result.returncode == 0, result.stderr
    assert words in result.stdout


def test_every_example_config_is_checked_here():
    names = {"kiel-trc.toml", "modbus-az.toml", "unisight.toml", "bisight.toml"}
    assert set(os.listdir(os.path.join(ROOT, "configs"))) == names
