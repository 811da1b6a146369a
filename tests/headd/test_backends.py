"""Backends by name, imported lazily."""

from __future__ import annotations

import subprocess
import sys

import pytest

from headd import backends
from headd.drivers.errors import NotAvailableError, NotConfiguredError


def test_known_backends_load_by_name():
    from headd.drivers.modbus import ModbusController
    from headd.drivers.trc import TrcController
    from headd.sim.backend import SimController, SimStereoCamera
    assert backends.motion_backend("trc") is TrcController
    assert backends.motion_backend("modbus") is ModbusController
    assert backends.motion_backend("sim") is SimController
    assert backends.camera_backend("sim") is SimStereoCamera


def test_unknown_backend_lists_the_allowed_ones():
    with pytest.raises(NotConfiguredError,
                       match="unknown motion backend 'canbus'.*modbus, replay, sim, trc"):
        backends.motion_backend("canbus")


def test_missing_dependency_names_the_package(monkeypatch):
    monkeypatch.setitem(backends.MOTION_BACKENDS, "exotic", ("no_such_vendor_lib.drive", "X"))
    with pytest.raises(NotAvailableError, match="needs the Python package 'no_such_vendor_lib'"):
        backends.motion_backend("exotic")


def test_importing_the_drivers_imports_no_backend_and_nothing_else_of_headd(tmp_path):
    code = ("import sys, headd.drivers, headd.drivers.interface, headd.drivers.model; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('serial', 'pymodbus', 'zenoh', 'cv2') or (m.startswith('headd.') and not "
            "m.startswith('headd.drivers'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=tmp_path).stdout.strip()
    assert out == "[]"
