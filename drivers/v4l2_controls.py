"""The V4L2 controls headd sets on each camera through OpenCV's properties — exposure,
gain, white balance and their automatic modes — and what each camera kept of them.

OpenCV's V4L2 backend hands a property's value to the driver rounded to an integer (its
normalised ranges, ``CAP_PROP_MODE``, stay off): the driver clamps it to the control's
range and step, or refuses it (``set`` returns False: out of range, a menu item it does
not have, a control inactive in the present mode), and ``get`` returns -1 for a control
the camera does not have. So each control asked is read back, and one the camera did
not take as asked is logged with the value it kept.

V4L2's exposure menu (``exposure_auto``) is 0 auto, 1 manual, 2 shutter priority, 3
aperture priority; a UVC camera offers 1 and 3, so automatic exposure is 3 (the camera
chooses the exposure time) and manual is 1. The exposure time is V4L2's
``exposure_time_absolute``, in units of 100 us. The automatic modes are set before the
values they govern: a camera in automatic exposure takes no exposure time of its own.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import cv2

log = logging.getLogger(__name__)

ControlValue = int | bool


@dataclass(frozen=True)
class CameraControls:
    """The controls asked of both cameras; None leaves a camera's own."""

    auto_exposure: bool | None = None
    exposure: int | None = None            # exposure_time_absolute, 100 us units
    gain: int | None = None
    auto_white_balance: bool | None = None
    white_balance: int | None = None       # white_balance_temperature, kelvin


@dataclass(frozen=True)
class ControlReading:
    """One control of one camera: what was asked (None: nothing, the camera's own) and
    what the camera holds after it (None: it has no such control)."""

    asked: ControlValue | None
    kept: ControlValue | None

    @property
    def as_asked(self) -> bool:
        return self.asked is None or self.kept == self.asked

    def to_json(self) -> dict[str, ControlValue | None]:
        return {"asked": self.asked, "kept": self.kept}


@dataclass(frozen=True)
class _Control:
    name: str
    prop: int
    to_device: Callable[[Any], int]
    from_device: Callable[[int], ControlValue]


def _exposure_menu(automatic: bool) -> int:
    return 3 if automatic else 1          # aperture priority; manual


def _is_automatic_exposure(menu: int) -> bool:
    # auto, aperture priority: the camera chooses the exposure time
    return menu in (0, 3)


# In the order they are set: each automatic mode before the value it governs.
CONTROLS = (
    _Control("auto_exposure", cv2.CAP_PROP_AUTO_EXPOSURE, _exposure_menu,
             _is_automatic_exposure),
    _Control("exposure", cv2.CAP_PROP_EXPOSURE, int, int),
    _Control("gain", cv2.CAP_PROP_GAIN, int, int),
    _Control("auto_white_balance", cv2.CAP_PROP_AUTO_WB, int, bool),
    _Control("white_balance", cv2.CAP_PROP_WB_TEMPERATURE, int, int),
)
NO_SUCH_CONTROL = -1.0                    # what OpenCV's V4L2 backend gets for one


def apply_controls(capture: Any, controls: CameraControls,
                   camera: str) -> dict[str, ControlReading]:
    """Set the controls asked on an open ``capture`` and read every control back; a
    warning names ``camera``, the control, the value asked and the value kept for each
    one not kept as asked."""
    readings: dict[str, ControlReading] = {}
    for control in CONTROLS:
        asked = getattr(controls, control.name)
        taken = True
        if asked is not None:
            taken = bool(capture.set(control.prop, control.to_device(asked)))
        value = capture.get(control.prop)
        kept = None if value == NO_SUCH_CONTROL else control.from_device(round(value))
        reading = readings[control.name] = ControlReading(asked, kept)
        if not reading.as_asked:
            log.warning("%s: %s asked %s, kept %s", camera, control.name, _show(asked),
                        "none (the camera has no such control)" if kept is None
                        else _show(kept) + ("" if taken else " (refused)"))
    return readings


def _show(value: ControlValue | None) -> str:
    return str(value).lower() if isinstance(value, bool) else str(value)
