"""A video file behind a UVC camera's controls, for the V4L2 driver's tests.

A ``cv2.VideoCapture`` on a file takes no controls, so :class:`UvcFileCapture` answers
the control properties as OpenCV's V4L2 backend does for a real camera
(:mod:`headd.drivers.v4l2_controls`), from a :class:`UvcDevice` — the camera's own
table of controls, which outlives any one capture (as a device's values outlive the
program that set them) until it is power-cycled (unplugged). A value is rounded, then
the device refuses it (``set`` is False, the value stays) when the control is missing,
inactive in the present automatic mode, a menu item it has not, or out of range on a
device that says ERANGE; else it is clamped to the range and snapped to the step, as the
uvcvideo driver does. ``get`` of a missing control is -1. Every other property, and the
frames, are the file's.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2

from headd.drivers.v4l2_controls import CONTROLS

CONTROL_PROPS = frozenset(c.prop for c in CONTROLS)
MANUAL_EXPOSURE, APERTURE_PRIORITY = 1, 3


@dataclass
class UvcControl:
    low: int
    high: int
    default: int
    step: int = 1
    menu: tuple[int, ...] | None = None          # the items a menu control has
    clamps: bool = True                          # out of range: clamped, or refused (ERANGE)
    # Active only while another control holds a value: (its property, that value).
    active_when: tuple[int, int] | None = None
    value: int = field(init=False)

    def __post_init__(self) -> None:
        self.value = self.default


class UvcDevice:
    """One camera's controls, by OpenCV property."""

    def __init__(self, controls: dict[int, UvcControl]) -> None:
        self.controls = controls
        self.sets: list[tuple[int, float]] = []       # every set asked of it

    def power_cycle(self) -> None:
        """Unplugged and plugged back in: every control at its default again."""
        for control in self.controls.values():
            control.value = control.default

    def value(self, prop: int) -> int | None:
        control = self.controls.get(prop)
        return None if control is None else control.value

    def set(self, prop: int, value: float) -> bool:
        self.sets.append((prop, value))
        control = self.controls.get(prop)
        if control is None:
            return False
        if control.active_when is not None:
            other, needed = control.active_when
            if self.value(other) != needed:
                return False
        asked = round(value)
        if control.menu is not None:
            if asked not in control.menu:
                return False
            control.value = asked
            return True
        if not control.low <= asked <= control.high and not control.clamps:
            return False
        clamped = min(max(asked, control.low), control.high)
        control.value = control.low + round((clamped - control.low) / control.step) * control.step
        return True

    def get(self, prop: int) -> float:
        value = self.value(prop)
        return -1.0 if value is None else float(value)


def full_camera() -> UvcDevice:
    """A UVC webcam with every control (the ranges of a Logitech C920's)."""
    auto_wb = cv2.CAP_PROP_AUTO_WB
    return UvcDevice({
        cv2.CAP_PROP_AUTO_EXPOSURE: UvcControl(0, 3, APERTURE_PRIORITY,
                                               menu=(MANUAL_EXPOSURE, APERTURE_PRIORITY)),
        cv2.CAP_PROP_EXPOSURE: UvcControl(3, 2047, 250, active_when=(
            cv2.CAP_PROP_AUTO_EXPOSURE, MANUAL_EXPOSURE)),
        cv2.CAP_PROP_GAIN: UvcControl(0, 255, 0),
        auto_wb: UvcControl(0, 1, 1),
        cv2.CAP_PROP_WB_TEMPERATURE: UvcControl(2000, 6500, 4000, step=10,
                                                active_when=(auto_wb, 0)),
    })


def camera_without_white_balance() -> UvcDevice:
    """A camera with no white balance control at all, whose gain refuses a value out of
    its range (ERANGE) rather than clamping it."""
    return UvcDevice({
        cv2.CAP_PROP_AUTO_EXPOSURE: UvcControl(0, 3, APERTURE_PRIORITY,
                                               menu=(MANUAL_EXPOSURE, APERTURE_PRIORITY)),
        cv2.CAP_PROP_EXPOSURE: UvcControl(1, 5000, 156, active_when=(
            cv2.CAP_PROP_AUTO_EXPOSURE, MANUAL_EXPOSURE)),
        cv2.CAP_PROP_GAIN: UvcControl(0, 100, 32, clamps=False),
    })


class UvcFileCapture:
    """``cv2.VideoCapture(path)`` with ``device``'s controls."""

    def __init__(self, path: str, device: UvcDevice) -> None:
        self.capture = cv2.VideoCapture(path)
        self.device = device

    def set(self, prop: int, value: float) -> bool:
        if prop in CONTROL_PROPS:
            return self.device.set(prop, value)
        return self.capture.set(prop, value)

    def get(self, prop: int) -> float:
        if prop in CONTROL_PROPS:
            return self.device.get(prop)
        return self.capture.get(prop)

    def __getattr__(self, name: str) -> Any:
        # isOpened, grab, retrieve, release: the file's.
        return getattr(self.capture, name)
