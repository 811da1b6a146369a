"""Gaze control (Hansen & Sommer §5.1): where to look next, and how to get there.

Candidates are the local maxima of the confidence map c(x) — the summed, thresholded
Gabor magnitudes, whose maxima lie on edges and corners, where vergence is stable —
listed from upper left to lower right. The view's dense disparity map tells how far
each lies (:func:`with_distances`), and :func:`visiting_order` orders them so that the
moves between them are short. The dominant right camera is turned onto a candidate by
tilt and right vergence; the left camera onto the same point when its distance is known
(a fixation that starts verged), else it turns with the right one (a conjugate
movement, keeping the vergence angle), so that vergence starts from the last depth; pan
takes over when the right vergence would leave its range. A plan that any soft limit
forbids is not made.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import cv2
import numpy as np

from headd.control.history import move_seconds
from headd.drivers.kinematics import (
    CameraPose,
    aim_right_camera,
    camera_poses,
    direction_angles,
    head_rotation,
)
from headd.drivers.model import FIXED_DEG, HeadModel
from headd.vision.surface import CentreSurface, surface_at


@dataclass(frozen=True)
class Candidate:
    u: float                    # right image, full-size pixels
    v: float
    strength: float
    azimuth_deg: float
    elevation_deg: float
    direction: np.ndarray       # unit world direction from the right camera
    # What the view's dense disparity map holds about it (:func:`with_distances`): how far
    # along ``direction`` the point is, and how far the disparity around it departs from
    # a plane (px); None where the map did not measure it.
    distance_mm: float | None = None
    spread_px: float | None = None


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
            distance_mm: float | None = None) -> dict[str, float] | None:
    """Joint targets that turn the right camera onto ``direction`` (from where it is),
    or None when no plan within the soft limits exists. With ``distance_mm`` (the point's
    distance known: a fixation that starts verged) the left camera is turned onto that
    point in the same move; without, the point is taken at 3 m, which matters only
    through the small parallax of pan, and the vergence angle stays."""
    _, right = camera_poses(model, joints)
    far = 3000.0 if distance_mm is None else distance_mm
    target = right.centre + far * np.asarray(direction, float)
    # Tilt and right vergence, the left camera turning with the right one (or onto the
    # point); if either camera would leave its range, pan turns the head instead.
    for keep_pan in (True, False):
        plan = aim_right_camera(model, joints, target, keep_pan=keep_pan)
        plan["left_vergence"] = (float(joints["left_vergence"]) + float(joints["right_vergence"])
                                 - plan["right_vergence"] if distance_mm is None
                                 else left_vergence_onto(model, plan, target))
        if within_limits(model, plan):
            return plan
    return None


def left_vergence_onto(model: HeadModel, joints: Mapping[str, float],
                       target: np.ndarray) -> float:
    """The left vergence angle that puts the world point ``target`` on the left camera's
    optical axis at these pan and tilt angles (its horizontal part: the axis turns in
    the head's horizontal plane, through the camera's rotation centre)."""
    left, _ = camera_poses(model, joints)
    pivot = left.centre - model.geometry.optical_offset_mm * left.axis
    full = model.joints(joints)
    x, _, z = head_rotation(full["pan"], full["tilt"]).T @ (np.asarray(target, float) - pivot)
    return math.degrees(math.atan2(x, z))       # positive inward: towards +x


def ray_distance(left: CameraPose, right: CameraPose, right_px: tuple[float, float],
                 left_px: tuple[float, float], focal_px: float, cx: float,
                 cy: float) -> float | None:
    """How far along the right camera's ray through ``right_px`` the point seen at
    ``left_px`` in the left image lies (the rays' closest approach), or None when the
    rays do not meet in front of both cameras."""
    r = right.ray(*right_px, focal_px, cx, cy)
    q = left.ray(*left_px, focal_px, cx, cy)
    w = right.centre - left.centre
    b = float(r @ q)
    denom = 1.0 - b * b
    if denom <= 1e-12:                  # parallel rays: the point is at infinity
        return None
    t_right = (b * float(q @ w) - float(r @ w)) / denom
    t_left = (float(q @ w) - b * float(r @ w)) / denom
    return t_right if t_right > 0 and t_left > 0 else None


def view_surface(disparity: np.ndarray, valid: np.ndarray, u: float, v: float,
                 radius_px: int) -> CentreSurface | None:
    """The surface a view's dense map (x_left - x_right, on the left image's grid) holds
    around the right image's pixel (u, v): the plane through its valid pixels within
    ``radius_px`` of where that pixel's match lies in the left image (``surface_at``),
    or None where it measured too little there."""
    h, w = disparity.shape
    row, x = int(round(v)), u
    if not 0 <= row < h:
        return None
    for _ in range(3):                  # x - d(x) = u, from d(u): the map is smooth there
        col = int(round(x))
        if not 0 <= col < w:
            return None
        x = u + float(disparity[row, col])
    col = int(round(x))
    return surface_at(disparity, valid, row, col, radius_px) if 0 <= col < w else None


def with_distances(model: HeadModel, joints: Mapping[str, float], found: list[Candidate],
                   disparity: np.ndarray, valid: np.ndarray, *,
                   radius_px: int) -> list[Candidate]:
    """``found`` with what the dense map of the pair they were found in (taken at
    ``joints``) holds about each (:func:`view_surface`): its distance, triangulated from
    the plane's disparity, and the plane's spread."""
    cam = model.camera
    left, right = camera_poses(model, joints)
    out = []
    for cand in found:
        surface = view_surface(disparity, valid, cand.u, cand.v, radius_px)
        if surface is None:
            out.append(cand)
            continue
        distance = ray_distance(left, right, (cand.u, cand.v),
                                (cand.u + surface.disparity_px, cand.v),
                                cam.focal_px, cam.cx, cam.cy)
        out.append(replace(cand, distance_mm=distance, spread_px=surface.spread_px))
    return out


def move_time_s(model: HeadModel, start: Mapping[str, float], end: Mapping[str, float]) -> float:
    """How long a move from ``start`` to ``end`` takes: its slowest axis's jog."""
    return max((move_seconds(axis, float(end[name]) - float(start[name]))
                for name, axis in model.axes.items() if name in start and name in end),
               default=0.0)


def visiting_order(model: HeadModel, start: Mapping[str, float],
                   plans: list[Mapping[str, float]]) -> list[int]:
    """An order of ``plans`` (joint targets) from ``start`` that keeps the moves short:
    the nearest plan next (by :func:`move_time_s`), then improved by reversing runs of
    it (2-opt) while that shortens the whole path."""
    n = len(plans)
    if n < 2:
        return list(range(n))
    nodes = [start, *plans]
    cost = np.array([[move_time_s(model, a, b) for b in nodes] for a in nodes])
    order = [0]
    left = set(range(1, n + 1))
    while left:
        nearest = min(left, key=lambda j: cost[order[-1], j])
        order.append(nearest)
        left.remove(nearest)
    improved = True
    while improved:
        improved = False
        for i in range(1, n):
            for j in range(i + 1, n + 1):
                # Reversing order[i..j]: the moves into i and out of j change.
                after = cost[order[j], order[j + 1]] if j < n else 0.0
                now = cost[order[i - 1], order[i]] + after
                then = cost[order[i - 1], order[j]] + (
                    cost[order[i], order[j + 1]] if j < n else 0.0)
                if then < now - 1e-9:
                    order[i:j + 1] = order[i:j + 1][::-1]
                    improved = True
    return [k - 1 for k in order[1:]]
