"""``headd calibrate cameras --unit N``: the built-in simulator holds the board at scripted
poses, and the pairs are grabbed through its :class:`StereoCamera` like any camera's.

The script plays the operator: it aims the board with the head model's nominal geometry
(never a unit's truth), at the homed pose, in two kinds of view —

* for each camera, a 3x3 grid of places over its image (the corners are where distortion
  is largest), at each the board tilted 40 deg four ways, its far side towards the image
  centre (tilts separate the focal length from the distance, and several directions of
  tilt the principal point from tangential distortion: with one, cx wandered by 4 px);
* boards both cameras see whole, at two distances, straight and tilted 40 deg, for the
  pair's extrinsics.

On the ideal head this recovers fx, fy to 0.05 % and cx, cy to 0.25 px (corner RMS
0.026 px; measured with tests/headd/calibration/test_simulated.py's figures).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from functools import partial
from typing import Any

import numpy as np

from headd.calibration.board import Board, detect
from headd.calibration.images import Shot, measure
from headd.calibration.solve import View
from headd.drivers.interface import StereoFrame
from headd.drivers.kinematics import camera_poses
from headd.drivers.model import AXIS_NAMES, HeadModel

TILT_DEG = 40.0
# A single camera's view: the board across this much of the width. At 0.4 the principal
# points' standard errors were 0.48-0.52 px (unit 1's right cx 1.15 px off); at 0.55
# 0.18-0.33 px (all within 0.43 px), fewer views fitting the image (44-47 of 56).
SPAN = 0.55
GRID = (0.28, 0.5, 0.72)    # where those views sit, as fractions of the image
TILTS = 4                   # tilts at each place


def _rotation(about_x_deg: float, about_y_deg: float, roll_deg: float = 0.0) -> np.ndarray:
    ax, ay, az = (math.radians(a) for a in (about_x_deg, about_y_deg, roll_deg))
    rx = np.array([[1, 0, 0], [0, math.cos(ax), -math.sin(ax)], [0, math.sin(ax), math.cos(ax)]])
    ry = np.array([[math.cos(ay), 0, math.sin(ay)], [0, 1, 0], [-math.sin(ay), 0, math.cos(ay)]])
    rz = np.array([[math.cos(az), -math.sin(az), 0], [math.sin(az), math.cos(az), 0], [0, 0, 1]])
    return ry @ rx @ rz


def _towards_centre(i: int, n: int) -> float:
    """-1, 0 or 1: which way a board at place ``i`` of ``n`` tilts to face the centre."""
    return float(np.sign((n - 1) - 2 * i))


Aim = dict[str, tuple[float, float]]
NO_AIM: Aim = {"left": (0.0, 0.0), "right": (0.0, 0.0)}


def _single_views(board: Board, model: HeadModel,
                  aim: Aim = NO_AIM) -> list[tuple[str, np.ndarray, np.ndarray]]:
    cam = model.camera
    f, w, h = cam.focal_px, cam.width, cam.height
    distance = f * (board.columns + 1) * board.square_mm / (SPAN * w)
    d, n = TILT_DEG / math.sqrt(2), len(GRID)
    poses = []
    home = camera_poses(model, dict.fromkeys(AXIS_NAMES, 0.0))
    for side, pose in zip(("left", "right"), home, strict=True):
        for j, fy in enumerate(GRID):
            for i, fx in enumerate(GRID):
                du, dv = aim[side]
                ray = pose.ray(fx * (w - 1) - du, fy * (h - 1) - dv, f, cam.cx, cam.cy)
                centre = pose.centre + ray * distance / ray[2]
                sx, sy = _towards_centre(j, n) or 1.0, -_towards_centre(i, n) or 1.0
                tilts = ((0.0, TILT_DEG * sy), (TILT_DEG * sx, 0.0), (d * sx, -d * sy),
                         (-d * sx, d * sy))
                for k, (tx, ty) in enumerate(tilts[:TILTS]):
                    poses.append((f"{side}{j}{i}{k}", centre, _rotation(tx, ty, 8.0 * (i - j))))
    return poses


def _pair_views(board: Board, model: HeadModel) -> list[tuple[str, np.ndarray, np.ndarray]]:
    cam = model.camera
    # Near enough to fill the images, far enough for the board to be whole in both.
    near = 1.15 * cam.focal_px * ((board.columns + 1) * board.square_mm
                                  + model.geometry.baseline_mm) / (0.9 * cam.width)
    tilts = ((0, 0), (TILT_DEG, 0), (-TILT_DEG, 0), (0, TILT_DEG), (0, -TILT_DEG))
    return [(f"both{k}{n}", np.array([0.0, 0.0, z]), _rotation(tx, ty, 5.0 * n))
            for k, z in enumerate((near, 1.4 * near))
            for n, (tx, ty) in enumerate(tilts[:5 if k == 0 else 3])]


def board_poses(board: Board, model: HeadModel,
                aim: Aim = NO_AIM) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(name, centre of the corner grid in the world [mm], rotation) of each view; the
    single views aimed off by ``aim`` (see :func:`measure_aim`)."""
    return _single_views(board, model, aim) + _pair_views(board, model)


def measure_aim(frame: StereoFrame, board: Board, model: HeadModel,
                shown_at: np.ndarray) -> Aim:
    """Where each camera shows the board held at ``shown_at`` (straight on, facing the
    head) beside where the nominal model puts it (px): what an operator sees on the
    screen and allows for. A real unit's encoder zeros, camera mounting and principal
    points move its views by tens of pixels, enough to push a board meant for an image's
    edge out of it."""
    cam = model.camera
    home = camera_poses(model, dict.fromkeys(AXIS_NAMES, 0.0))
    aim = dict(NO_AIM)
    for side, image, pose in zip(("left", "right"), (frame.left, frame.right), home,
                                 strict=True):
        corners = detect(image, board)
        if corners is None:
            continue                     # not seen: aim as the model says
        x, y, z = pose.to_camera(shown_at[None, :])[0]
        predicted = np.array([cam.focal_px * x / z + cam.cx, cam.focal_px * y / z + cam.cy])
        du, dv = corners.mean(axis=0) - predicted
        aim[side] = (float(du), float(dv))
    return aim


def rig_builder(unit: int) -> Callable[..., Any]:
    """The one simulated-rig builder, building ``unit``."""
    from headd.simrig import SimRig

    return partial(SimRig.build, unit=unit)


def _shots(board: Board, model: HeadModel, build: Callable[..., Any]) -> Iterator[Shot]:
    from headd.sim.scene import Chessboard, chessboard_scene

    target = Chessboard(board.columns, board.rows, board.square_mm)
    _, centre, rotation = _pair_views(board, model)[0]            # straight on
    with build(chessboard_scene(target, centre, rotation), model) as rig:
        aim = measure_aim(rig.cameras.grab(), board, model, centre)
        for name, centre, rotation in board_poses(board, model, aim):
            rig.show(chessboard_scene(target, centre, rotation))
            frame = rig.cameras.grab()
            yield name, frame.left, frame.right


def from_simulator(unit: int, board: Board, model: HeadModel,
                   progress: Callable[[str], None]) -> tuple[list[View], tuple[int, int]]:
    """The views of the simulated ``unit``'s board poses."""
    build = rig_builder(unit)
    progress(f"simulated unit {unit}: the board of {board.describe()} at "
             f"{len(board_poses(board, model))} poses")
    return measure(_shots(board, model, build), board, progress)
