"""Backends by name, imported only when asked for (after python-can's table).

A robot without pymodbus still runs a serial head: the module of a backend is
imported when it is opened, and a missing dependency becomes a
:class:`NotAvailableError` naming the package to install. The ``sim`` entries
name the simulator's module by string, so ``drivers`` never imports ``sim``.
"""

from __future__ import annotations

import importlib
from typing import Any

from drivers.errors import NotAvailableError, NotConfiguredError

MOTION_BACKENDS: dict[str, tuple[str, str]] = {
    "trc": ("drivers.trc", "TrcController"),
    "modbus": ("drivers.modbus", "ModbusController"),
    "sim": ("sim.backend", "SimController"),
}

CAMERA_BACKENDS: dict[str, tuple[str, str]] = {
    "v4l2": ("drivers.v4l2", "V4l2StereoCamera"),
    "sim": ("sim.backend", "SimStereoCamera"),
}

_PACKAGE_OF_MODULE = {"serial": "pyserial", "pymodbus": "pymodbus", "cv2": "opencv-python-headless"}


def _load(table: dict[str, tuple[str, str]], kind: str, name: str) -> type:
    try:
        module_name, class_name = table[name]
    except KeyError:
        raise NotConfiguredError(f"unknown {kind} backend {name!r}; "
                                 f"allowed: {', '.join(sorted(table))}") from None
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        missing = (err.name or "").split(".")[0]
        package = _PACKAGE_OF_MODULE.get(missing, missing)
        raise NotAvailableError(f"{kind} backend {name!r} needs the Python package "
                                f"{package!r}, which is not installed") from err
    return getattr(module, class_name)


def motion_backend(name: str) -> type:
    """The class of motion backend ``name``."""
    return _load(MOTION_BACKENDS, "motion", name)


def camera_backend(name: str) -> type:
    """The class of camera backend ``name``."""
    return _load(CAMERA_BACKENDS, "camera", name)


def open_motion(name: str, *args: Any, **kwargs: Any) -> Any:
    """Construct (not yet open) motion backend ``name``."""
    return motion_backend(name)(*args, **kwargs)
