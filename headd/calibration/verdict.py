"""Whether a calibration is good or to be redone, and why: the thresholds that
docs/calibration.md quotes ("How to tell a good calibration"), defined here once.

A camera calibration is to be redone when a camera saw the board in too few views, when
its boards never reached one of its image's corners (the distortion is extrapolated
there), when a camera's or the pair's RMS is over :data:`MAX_CAMERA_RMS_PX`, or when
its principal point's standard error is over :data:`MAX_PRINCIPAL_STD_PX` (a pixel of
cx turns the optical axis by 0.08 deg on the Kiel head, which goes into the head
calibration's vergence zero). A head calibration is to be redone when its residual is
over :data:`MAX_HEAD_RESIDUAL_PX` or a zero's or the baseline's standard error is over
its bound (:data:`MAX_ZERO_STD_DEG`, :data:`MAX_BASELINE_STD_MM`: the accuracy asked
of the head's calibration)."""

from __future__ import annotations

from dataclasses import dataclass

from headd.calibration.coverage import Coverage
from headd.calibration.headfit import HeadFit
from headd.calibration.solve import Calibration
from headd.drivers.model import SIDES

MIN_CAMERA_VIEWS = 10            # views in which a camera saw the whole board
MIN_PAIR_VIEWS = 5               # views both saw (the fit refuses fewer than 3)
MAX_CAMERA_RMS_PX = 0.5          # each camera's and the pair's (0.2 px is good)
MAX_PRINCIPAL_STD_PX = 0.2       # cx's and cy's standard errors (simulator: 0.02-0.07)
MAX_HEAD_RESIDUAL_PX = 0.1       # over it something moved or the board is not flat
MAX_ZERO_STD_DEG = {"pan": 0.05, "tilt": 0.05, "left_vergence": 0.02,
                    "right_vergence": 0.02}
MAX_BASELINE_STD_MM = 0.3


@dataclass(frozen=True)
class Verdict:
    """``good``, or the reasons to redo the calibration."""

    reasons: tuple[str, ...] = ()

    @property
    def good(self) -> bool:
        return not self.reasons

    def line(self) -> str:
        """The verdict line: ``good`` or ``redo: <why>; <why>``."""
        return "good" if self.good else "redo: " + "; ".join(self.reasons)

    def to_json(self) -> dict:
        return {"good": self.good, "redo": list(self.reasons)}


def _listed(names: list[str]) -> str:
    return " and ".join(names) if len(names) < 3 else f"{', '.join(names[:-1])} and {names[-1]}"


def over(value: float, bound: float) -> bool:
    """Whether a figure is over its bound; one that is not a number (NaN, infinite: a
    degenerate fit) is, since nothing says it is within."""
    return not value <= bound


def camera_verdict(cal: Calibration, coverage: Coverage) -> Verdict:
    """The verdict on a camera calibration made from the views ``coverage`` counts."""
    reasons = []
    for side in SIDES:
        fit = getattr(cal, side)
        if fit.views < MIN_CAMERA_VIEWS:
            reasons.append(f"the {side} camera saw the board in {fit.views} views, fewer "
                           f"than {MIN_CAMERA_VIEWS}")
        missing = coverage.missing_corners(side)
        if missing:
            reasons.append(f"the {side} camera's boards never reached its image's "
                           f"{_listed(missing)} corner{'s' * (len(missing) > 1)}")
        if over(fit.rms_px, MAX_CAMERA_RMS_PX):
            reasons.append(f"the {side} camera's RMS {fit.rms_px:.2f} px is over "
                           f"{MAX_CAMERA_RMS_PX:g} px")
        for name, std in zip(("cx", "cy"), fit.std_px[2:], strict=True):
            if over(std, MAX_PRINCIPAL_STD_PX):
                reasons.append(f"the {side} camera's {name} standard error {std:.2f} px is "
                               f"over {MAX_PRINCIPAL_STD_PX:g} px")
    if cal.stereo.views < MIN_PAIR_VIEWS:
        reasons.append(f"both cameras saw the board in {cal.stereo.views} views, fewer than "
                       f"{MIN_PAIR_VIEWS}")
    if over(cal.stereo.rms_px, MAX_CAMERA_RMS_PX):
        reasons.append(f"the pair's RMS {cal.stereo.rms_px:.2f} px is over "
                       f"{MAX_CAMERA_RMS_PX:g} px")
    return Verdict(tuple(reasons))


def head_verdict(fit: HeadFit) -> Verdict:
    """The verdict on a head calibration: its residual and standard errors."""
    residual_px, std_errors, baseline_std_mm = (fit.residual_px, fit.std_errors,
                                                fit.baseline_std_mm)
    reasons = []
    if over(residual_px, MAX_HEAD_RESIDUAL_PX):
        reasons.append(f"the residual {residual_px:.3f} px is over {MAX_HEAD_RESIDUAL_PX:g} "
                       "px: something moved during the poses, or the board is not flat")
    for axis, bound in MAX_ZERO_STD_DEG.items():
        std = std_errors.get(f"zero_{axis}", 0.0)
        if over(std, bound):
            reasons.append(f"the {axis} zero's standard error {std:.3f} deg is over "
                           f"{bound:g} deg")
    if over(baseline_std_mm, MAX_BASELINE_STD_MM):
        reasons.append(f"the baseline's standard error {baseline_std_mm:.2f} mm is over "
                       f"{MAX_BASELINE_STD_MM:g} mm")
    return Verdict(tuple(reasons))


def check_verdict(result: dict) -> Verdict:
    """The verdict of ``headd calibrate check`` (:func:`headd.calibration.head.check`'s
    result): good while the calibration holds, else redo naming each camera that is off
    (a failing check has at least one: the two cameras' RMS together is never above
    both)."""
    if result["holds"]:
        return Verdict()
    where = " and ".join(f"the {side} camera's corners are {result[f'{side}_rms_px']:.2f} px"
                         for side in result["off"])
    return Verdict((f"{where} from where the calibration puts them (limit "
                    f"{result['limit_px']:.2f} px): a camera moved or an axis was re-homed",))
