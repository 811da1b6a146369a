"""A head's axes in true angles: a :class:`MotionController` whose readings are
corrected by the calibrated encoder zeros (true = read - offset) and whose targets are
offset back (read = true + offset), so that everything above it works in the angles the
head model means (a vergence of 0 is parallel optical axes; pan 0 straight ahead)."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import replace
from typing import Any

from headd.drivers.interface import AxisState, MotionController
from headd.drivers.model import GeometryUncertainty, HeadModel


class TrueAngleMotion:
    """``raw`` with its encoder zeros at ``zero_offsets_deg`` (per axis, degrees)."""

    def __init__(self, raw: MotionController, zero_offsets_deg: Mapping[str, float]) -> None:
        self.raw = raw
        self.offsets = dict(zero_offsets_deg)

    def _true(self, states: dict[str, AxisState]) -> dict[str, AxisState]:
        return {name: replace(s, position_deg=s.position_deg - self.offsets.get(name, 0.0))
                for name, s in states.items()}

    def to_readings(self, joints: Mapping[str, float]) -> dict[str, float]:
        return {name: v + self.offsets.get(name, 0.0) for name, v in joints.items()}

    def read_state(self) -> dict[str, AxisState]:
        return self._true(self.raw.read_state())

    def read_axes(self, names: Iterable[str]) -> dict[str, AxisState]:
        return self._true(self.raw.read_axes(names))

    def read_positions(self, names: Iterable[str]) -> dict[str, float]:
        return {name: deg - self.offsets.get(name, 0.0)
                for name, deg in self.raw.read_positions(names).items()}

    @property
    def last_state(self) -> dict[str, AxisState]:
        return self._true(self.raw.last_state)

    def move(self, targets: Mapping[str, float], *,
             check: Callable[[], None] | None = None) -> None:
        self.raw.move(self.to_readings(targets), check=check)

    def __getattr__(self, name: str) -> Any:
        # Relative moves, speeds, stops and waits are the raw controller's own.
        if name == "raw":
            raise AttributeError(name)
        return getattr(self.raw, name)


def with_kinematics(cameras: Any, motion: MotionController, model: HeadModel,
                    truth: Callable[[dict[str, float]], float | None] | None
                    ) -> tuple[Any, HeadModel, Any]:
    """The motion, model and truth to use with ``cameras`` (calibrated): with the head's
    calibration in its file, the axes in true angles (their soft limits too) and the
    model's baseline the calibrated one (the optical centres'), with the standard errors
    of the baseline and the vergence zeros; without, all as they were."""
    head = getattr(getattr(cameras, "calibration", None), "kinematics", None)
    if head is None:
        return motion, model, truth
    true = TrueAngleMotion(motion, head.kinematics.zero_offsets_deg)
    model = true_angle_model(model, head)
    if truth is not None:
        raw_truth = truth

        def truth(joints: dict[str, float]) -> float | None:
            return raw_truth(true.to_readings(joints))

    return true, model, truth


def true_angle_model(model: HeadModel, head: Any) -> HeadModel:
    """``model`` as a head calibration (``head``, a HeadFit) makes it in true angles: the
    soft limits moved by the zeros, the calibrated baseline (the optical centres') with
    its standard error and the vergence zeros'. What the daemon's explorer aims with, so
    what a pixel's direction is reckoned in (``headd web``)."""
    offsets = head.kinematics.zero_offsets_deg
    std = head.std_errors
    # The soft limits are in readings (the controller checks them so): in true angles
    # they lie the zero offset lower, so that what the explorer plans within them is
    # within them as a reading.
    axes = {name: replace(spec, min_deg=spec.min_deg - offsets.get(name, 0.0),
                          max_deg=spec.max_deg - offsets.get(name, 0.0))
            for name, spec in model.axes.items()}
    return replace(model, axes=axes,
                   geometry=replace(model.geometry, baseline_mm=head.baseline_mm),
                   uncertainty=GeometryUncertainty(
                       head.baseline_std_mm, (std.get("zero_left_vergence", 0.0),
                                              std.get("zero_right_vergence", 0.0))))
