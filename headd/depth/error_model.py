"""The theoretical maximum errors of Interaction Range's appendix, and its Table II.

First-order worst-case error bounds of the three depth cues, from eq. 1 (vergence),
eq. 2 (stereo disparity after active rectification) and eq. 3 (familiar size), averaged
over each range as Table II does (uniformly over the depths of the range).

Two corrections to the appendix as printed, each of which the paper's own Table II
confirms to the hundredth of a millimetre: dz/dW is (z - r - f) / W (printed as
(w - r - f) / W), and familiar size, like stereo disparity, carries the term
|dz/dr| dr = dr of eq. 3's "+ r" (not printed for it). Without them the familiar-size
row comes out 13.0 / 30.2 / 53.2 mm, with them 19.54 / 41.18 / 68.62 as the paper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from headd.drivers.model import HeadModel

RANGES_MM: dict[str, tuple[float, float]] = {
    "near": (300.0, 700.0), "middle": (700.0, 1100.0), "far": (1100.0, 1500.0)}


@dataclass(frozen=True)
class Tolerances:
    """The inaccuracies of Interaction Range §IV."""

    baseline_mm: float = 1.0          # db
    rotation_mm: float = 1.0          # dr
    object_width_mm: float = 1.0      # dW
    vergence_deg: float = 0.18        # d theta_v
    focal_mm: float = 0.1             # df
    disparity_px: float = 0.5         # dd
    width_px: float = 0.5             # dw


@dataclass(frozen=True)
class CueGeometry:
    baseline_mm: float                # b
    focal_mm: float                   # f
    rotation_mm: float                # r: rotation centre to image plane
    pixel_pitch_mm: float
    object_width_mm: float = 90.0     # W: the objects' average size (Interaction Range)


def cue_geometry(model: HeadModel, object_width_mm: float = 90.0) -> CueGeometry:
    """The appendix's parameters of a head model: its r is the rotation centre to the
    image plane, the model's optical offset less f."""
    f = model.camera.focal_mm
    return CueGeometry(baseline_mm=model.geometry.baseline_mm, focal_mm=f,
                       rotation_mm=model.geometry.optical_offset_mm - f,
                       pixel_pitch_mm=model.camera.pixel_pitch_mm,
                       object_width_mm=object_width_mm)


def model_tolerances(model: HeadModel) -> Tolerances:
    """Interaction Range's inaccuracies, the vergence one the coarser vergence axis's
    count."""
    return Tolerances(vergence_deg=max(model.axes["left_vergence"].resolution_deg,
                                       model.axes["right_vergence"].resolution_deg))


def vergence_error(z: float, g: CueGeometry, t: Tolerances) -> float:
    dz_db = z / g.baseline_mm
    dz_dtheta = g.baseline_mm / (4 * math.sin(math.atan(g.baseline_mm / (2 * z))) ** 2)
    return abs(dz_db) * t.baseline_mm + abs(dz_dtheta) * math.radians(t.vergence_deg)


def disparity_error(z: float, g: CueGeometry, t: Tolerances) -> float:
    b, f, r = g.baseline_mm, g.focal_mm, g.rotation_mm
    return ((z - r - f) / b * t.baseline_mm + (z - r) / f * t.focal_mm
            + (z - r - f) ** 2 / (b * f) * t.disparity_px * g.pixel_pitch_mm + t.rotation_mm)


def familiar_size_error(z: float, g: CueGeometry, t: Tolerances) -> float:
    W, f, r = g.object_width_mm, g.focal_mm, g.rotation_mm
    return ((z - r) / f * t.focal_mm + (z - r - f) / W * t.object_width_mm
            + (z - r - f) ** 2 / (W * f) * t.width_px * g.pixel_pitch_mm + t.rotation_mm)


def table_ii(g: CueGeometry, t: Tolerances = Tolerances(),
             samples: int = 4001) -> dict[str, dict[str, float]]:
    """Average theoretical maximum error (mm) of each cue in each range."""
    out = {}
    for name, (lo, hi) in RANGES_MM.items():
        zs = np.linspace(lo, hi, samples)
        out[name] = {cue: round(float(np.mean([fn(z, g, t) for z in zs])), 2) for cue, fn in
                     (("vergence", vergence_error), ("sd", disparity_error),
                      ("fs", familiar_size_error))}
    return out
