"""Gaze control (Hansen & Sommer §5.1): where to look next, and how to get there.

Candidates are the local maxima of the confidence map c(x) — the summed, thresholded
Gabor magnitudes, whose maxima lie on edges and corners, where vergence is stable —
listed from upper left to lower right, skipping directions already measured. The
dominant right camera is turned onto a candidate by tilt and right vergence; the left
camera turns with it (a conjugate movement, keeping the vergence angle), so that
vergence starts from the last depth; pan takes over when the right vergence would
leave its range. A plan that any soft limit forbids is not made.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import cv2
import numpy as np

from headd.drivers.kinematics import aim_right_camera, camera_poses, direction_angles
from headd.drivers.model import FIXED_DEG, HeadModel


@dataclass(frozen=True)
class Candidate:
    u: float                    # right image, full-size pixels
    v: float
    strength: float
    azimuth_deg: float
    elevation_deg: float
    direction: np.ndarray       # unit world direction from the right camera


def local_maxima(energy: np.ndarray, confident: np.ndarray, *, window: int = 5,
                 rows: tuple[int, int] | None = None) -> list[tuple[int, int, float]]:
    """(row, col, value) of the confident local maxima of ``energy`` (strict within a
    ``window`` x ``window`` neighbourhood), upper left to lower right."""
    dilated = cv2.dilate(energy, np.ones((window, window), np.uint8))
    peaks = confident & (energy >= dilated) & (energy > 0)
    if rows is not None:
        band = np.zeros_like(peaks)
        band[max(0, rows[0]):max(0, rows[1])] = True
        peaks &= band
    ys, xs = np.nonzero(peaks)          # row-major: upper left to lower right
    return [(int(y), int(x), float(energy[y, x])) for y, x in zip(ys, xs, strict=True)]


def candidates(model: HeadModel, joints: Mapping[str, float], energy: np.ndarray,
               confident: np.ndarray, level: int, *,
               elevation_range: tuple[float, float] | None = None,
               azimuth_range: tuple[float, float] | None = None,
               window: int = 5) -> list[Candidate]:
    """Gaze candidates in the right image of a level's confidence map, as world
    directions, within the given azimuth and elevation ranges."""
    cam = model.camera
    scale = 2 ** level
    _, right = camera_poses(model, joints)
    out = []
    for row, col, value in local_maxima(energy, confident, window=window):
        # A level's pixel (i, j) covers full-size pixels from i * 2^l: its centre.
        u, v = (col + 0.5) * scale - 0.5, (row + 0.5) * scale - 0.5
        direction = right.ray(u, v, cam.focal_px, cam.cx, cam.cy)
        az, el = direction_angles(direction)
        if elevation_range and not elevation_range[0] <= el <= elevation_range[1]:
            continue
        if azimuth_range and not azimuth_range[0] <= az <= azimuth_range[1]:
            continue
        out.append(Candidate(u, v, value, az, el, direction))
    return out


# How far a plan may ask an axis the head has not (fixed at FIXED_DEG) to turn: a plan's
# own rounding, not a motion.
_FIXED_TOLERANCE_DEG = 1e-6


def within_limits(model: HeadModel, joints: Mapping[str, float]) -> bool:
    """Every axis of ``joints`` within its soft limits, and one the head has not at its
    fixed angle."""
    return all(model.axes[name].within_limits(float(deg)) if name in model.axes
               else abs(float(deg) - FIXED_DEG) <= _FIXED_TOLERANCE_DEG
               for name, deg in joints.items())


def saccade(model: HeadModel, joints: Mapping[str, float], direction: np.ndarray,
            distance_mm: float = 3000.0) -> dict[str, float] | None:
    """Joint targets that turn the right camera onto ``direction`` (from where it is),
    or None when no plan within the soft limits exists. The point is taken at
    ``distance_mm`` (it matters only through the small parallax of pan)."""
    _, right = camera_poses(model, joints)
    target = right.centre + distance_mm * np.asarray(direction, float)
    # Tilt and right vergence, the left camera turning with the right one (the vergence
    # angle stays); if either camera would leave its range, pan turns the head instead.
    plan = aim_right_camera(model, joints, target, keep_pan=True)
    plan["left_vergence"] = (float(joints["left_vergence"]) + float(joints["right_vergence"])
                             - plan["right_vergence"])
    if within_limits(model, plan):
        return plan
    plan = aim_right_camera(model, joints, target, keep_pan=False)
    return plan if within_limits(model, plan) else None
