"""The systemd unit, checked by systemd's own tools where they are installed."""

from __future__ import annotations

import os
import re
import shutil
import subprocess

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
UNIT = os.path.join(ROOT, "systemd", "headd.service")

needs_systemd_analyze = pytest.mark.skipif(shutil.which("systemd-analyze") is None,
                                           reason="systemd-analyze is not installed")


@needs_systemd_analyze
def test_systemd_analyze_verify_says_nothing():
    result = subprocess.run(["systemd-analyze", "verify", UNIT], capture_output=True, text=True,
                            timeout=60, cwd=ROOT)
    assert result.returncode == 0 and result.stdout == "" and result.stderr == "", (
        result.stdout + result.stderr)


@needs_systemd_analyze
def test_security_exposure_is_at_most_3():
    result = subprocess.run(["systemd-analyze", "security", "--offline=true", "--no-pager",
                             UNIT], capture_output=True, text=True, timeout=60, cwd=ROOT)
    found = re.search(r"Overall exposure level for headd\.service: (\d+\.\d+)", result.stdout)
    assert found, result.stdout + result.stderr
    assert float(found.group(1)) <= 3.0, result.stdout


def test_the_unit_runs_the_daemon_as_the_issue_asks():
    text = open(UNIT).read()
    settings = {}
    for line in text.splitlines():
        if "=" in line and not line.startswith("#"):
            key, value = line.split("=", 1)
            settings.setdefault(key, []).append(value)
    assert settings["Type"] == ["notify"] and settings["Restart"] == ["on-failure"]
    assert settings["WatchdogSec"] and settings["User"] == ["headd"]
    assert set(settings["SupplementaryGroups"][0].split()) == {"dialout", "video"}
    assert "--config /etc/headd/headd.toml" in settings["ExecStart"][0]
    devices = " ".join(settings["DeviceAllow"])
    assert "ttyUSB" in devices and "video4linux" in devices
    for key in ("NoNewPrivileges", "ProtectHome"):
        assert settings[key] == ["yes"]
    assert settings["ProtectSystem"] == ["strict"]


def _bytes(value: str) -> int:
    units = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30}
    return int(value[:-1]) * units[value[-1]] if value[-1] in units else int(value)


def test_memory_is_bounded_by_the_unit():
    """The daemon's resident set is about 125 MB exploring on the simulator (headd bench
    flood: 115 idle): systemd throttles it well above that and stops it short of what a
    flood once made it take (500 MB and more)."""
    settings = {}
    for line in open(UNIT).read().splitlines():
        if "=" in line and not line.startswith("#"):
            key, value = line.split("=", 1)
            settings[key] = value
    high, most = _bytes(settings["MemoryHigh"]), _bytes(settings["MemoryMax"])
    assert 200 << 20 <= high < most <= 512 << 20
    assert settings["MemorySwapMax"] == "0"


def _install_steps() -> list[list[str]]:
    """The deployment guide's steps that install a file (``install [-D] [-m MODE] [-g GROUP]
    SRC DEST``; docs/deployment.md, which the README links), as argument lists without
    the options."""
    steps = []
    for line in open(os.path.join(ROOT, "docs", "deployment.md")).read().splitlines():
        words = line.split("#")[0].split()
        if words[:1] == ["install"] and "-d" not in words:
            args, skip = [], False
            for word in words[1:]:
                if skip:
                    skip = False
                elif word in ("-m", "-g", "-o"):
                    skip = True
                elif not word.startswith("-"):
                    args.append(word)
            steps.append(args)
    return steps


def test_the_documentation_the_unit_names_is_installed_by_the_deployment_guide():
    """Each file:// of Documentation= is the target of an install step of
    docs/deployment.md, from a file of this tree."""
    docs = [url for line in open(UNIT).read().splitlines() if line.startswith("Documentation=")
            for url in line.split("=", 1)[1].split()]
    files = [url.removeprefix("file://") for url in docs if url.startswith("file://")]
    assert files, docs
    installed = {dest: src for src, dest in (step for step in _install_steps() if len(step) == 2)}
    for path in files:
        assert path in installed, f"{path}: no install step of docs/deployment.md puts it there"
        assert os.path.isfile(os.path.join(ROOT, installed[path])), installed[path]
