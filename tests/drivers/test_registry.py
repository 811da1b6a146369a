"""Backends by name, imported lazily; the one-way dependency of the packages."""

from __future__ import annotations

import pathlib
import re
import subprocess
import sys

import pytest

from drivers import registry
from drivers.errors import NotAvailableError, NotConfiguredError

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_known_backends_load_by_name():
    from drivers.modbus import ModbusController
    from drivers.trc import TrcController
    from sim.backend import SimController
    assert registry.motion_backend("trc") is TrcController
    assert registry.motion_backend("modbus") is ModbusController
    assert registry.motion_backend("sim") is SimController


def test_unknown_backend_lists_the_allowed_ones():
    with pytest.raises(NotConfiguredError, match="unknown motion backend 'canbus'.*modbus, sim, trc"):
        registry.motion_backend("canbus")


def test_missing_dependency_names_the_package(monkeypatch):
    monkeypatch.setitem(registry.MOTION_BACKENDS, "exotic", ("no_such_vendor_lib.drive", "X"))
    with pytest.raises(NotAvailableError, match="needs the Python package 'no_such_vendor_lib'"):
        registry.motion_backend("exotic")


def test_importing_drivers_imports_no_backend_and_no_other_package():
    code = ("import sys, drivers, drivers.registry, drivers.interface; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('sim', 'headd', 'serial', 'pymodbus', 'zenoh', 'cv2')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT).stdout.strip()
    assert out == "[]"


@pytest.mark.parametrize("package,forbidden", [("drivers", ("sim", "headd")), ("sim", ("headd",))])
def test_imports_run_one_way(package, forbidden):
    pattern = re.compile(rf"^\s*(from|import)\s+({'|'.join(forbidden)})\b", re.M)
    offenders = [str(p.relative_to(ROOT)) for p in (ROOT / package).rglob("*.py")
                 if pattern.search(p.read_text())]
    assert offenders == []
