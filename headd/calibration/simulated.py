"""``headd calibrate cameras --unit N``: the built-in simulator holds the board at scripted
poses, and the pairs are grabbed through its :class:`StereoCamera` like any camera's.

The script plays the operator: it aims the board with the head model's nominal geometry
(never a unit's truth), at the homed pose, in two kinds of view —

* for each camera, a 3x3 grid of places over its image (the corners are where distortion
  is largest), at two distances, at each the board tilted 40 deg six ways: four with its
  far side towards the image centre, two away from it (tilts separate the focal length
  from the distance, and several directions of tilt the principal point from tangential
  distortion: with one, cx wandered by 4 px). A view whose board would leave the image
  (as the model and the measured aim place it) is moved towards the centre until it fits,
  and where no step on the way does, the same a tenth farther away at a time;
* boards both cameras see whole, at two distances, straight and tilted 40 deg, for the
  pair's extrinsics.

Measured on units 1-3 (``headd calibrate cameras --unit N``, scored against ``headd sim
truth``): the principal points' standard errors 0.05-0.07 px with these 216 single views
(108 a camera, 116 with the pairs), against 0.25-0.33 px with the earlier 72 (one
distance, four tilts: 36 a camera); cx and cy within
0.09 px of the truth, against 0.43 px before (then also with the board's images sampled
once a pixel: headd.sim.optics). Grabbing and finding the 224 pairs took 12-21 s; with
the board drawn only where it reaches, the whole of ``headd calibrate cameras --unit 1``
takes 9.6-11.9 s of CPU against 14.6-17.8 s (2026-12-25, three runs each on two busy
cores), with the same images and figures. The
humanoid head's wide lens keeps all 224 by moving its near tilted views farther (it kept
144-152 without, and unit 3's left cx was 0.17 px off; with them 0.09 px).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator, Sequence
from functools import partial
from typing import Any

import numpy as np

from headd.calibration.board import Board, detect
from headd.calibration.images import Shot, Watch, measure
from headd.calibration.solve import View
from headd.drivers.interface import StereoFrame
from headd.drivers.kinematics import CameraPose, camera_poses, project
from headd.drivers.model import AXIS_NAMES, HeadModel

TILT_DEG = 40.0
# A single camera's view: the board across this much of the width at the far distance,
# and nearer by DISTANCES. At 0.4 the principal points' standard errors were 0.48-0.52 px
# (unit 1's right cx 1.15 px off); at 0.55 and one distance 0.18-0.33 px.
SPAN = 0.7
DISTANCES = (1.0, 0.75)
GRID = (0.28, 0.5, 0.72)    # where those views sit, as fractions of the image
TILTS = 6                   # tilts at each place
FIT_MARGIN_PX = 12.0        # a view's board kept this far inside the image, as aimed
FIT_STEPS = 12              # towards the image centre, a twelfth of the way at a time
FIT_FARTHER = 5             # then a tenth farther away each time, up to half again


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


def _tilts(sx: float, sy: float) -> tuple[tuple[float, float], ...]:
    """(about x, about y) in degrees of a place's views: four with the board's far side
    towards the image centre (``sx``, ``sy``), two away from it."""
    t, d = TILT_DEG, TILT_DEG / math.sqrt(2)
    return ((0.0, t * sy), (t * sx, 0.0), (d * sx, -d * sy), (-d * sx, d * sy),
            (0.0, -t * sy), (-t * sx, 0.0))[:TILTS]


def _fitted_centre(pose: CameraPose, place: tuple[float, float], distance: float,
                   rotation: np.ndarray, board: Board, model: HeadModel,
                   aim: tuple[float, float]) -> np.ndarray | None:
    """Where to hold the board for a view at ``place`` (fractions of the image): there,
    or the first of the steps from there towards the centre (the last eleven twelfths of
    the way) that keeps it inside the image as aimed; where none does, the same a tenth
    farther away, up to :data:`FIT_FARTHER` times (a wide lens's near, tilted board
    grows past its image: the humanoid head kept 20 of its 54 near views without); None
    when none does."""
    from headd.sim.scene import Chessboard

    cam = model.camera
    f, w, h = cam.focal_px, cam.width, cam.height
    target = Chessboard(board.columns, board.rows, board.square_mm)
    across, down = target.corner_terms(rotation)        # once, not at every step
    for farther, step in itertools.product(range(FIT_FARTHER + 1), range(FIT_STEPS)):
        a = step / FIT_STEPS
        fx, fy = ((1 - a) * p + a * 0.5 for p in place)
        ray = pose.ray(fx * (w - 1) - aim[0], fy * (h - 1) - aim[1], f, cam.cx, cam.cy)
        centre = pose.centre + ray * distance * (1.0 + 0.1 * farther) / ray[2]
        uv = project(pose, centre + across + down, f, cam.cx, cam.cy) + aim
        if (uv.min(axis=0) > FIT_MARGIN_PX).all() and \
                (uv.max(axis=0) < np.array([w - 1, h - 1]) - FIT_MARGIN_PX).all():
            return centre
    return None


def _single_views(board: Board, model: HeadModel, aim: Aim = NO_AIM,
                  places: Sequence[float] = GRID) -> list[tuple[str, np.ndarray, np.ndarray]]:
    cam = model.camera
    far = cam.focal_px * (board.columns + 1) * board.square_mm / (SPAN * cam.width)
    n = len(places)
    poses = []
    home = camera_poses(model, dict.fromkeys(AXIS_NAMES, 0.0))
    for side, pose in zip(("left", "right"), home, strict=True):
        for m, j, i in itertools.product(range(len(DISTANCES)), range(n), range(n)):
            sx, sy = _towards_centre(j, n) or 1.0, -_towards_centre(i, n) or 1.0
            for k, (tx, ty) in enumerate(_tilts(sx, sy)):
                rotation = _rotation(tx, ty, 8.0 * (i - j))
                centre = _fitted_centre(pose, (places[i], places[j]), far * DISTANCES[m],
                                        rotation, board, model, aim[side])
                if centre is not None:
                    poses.append((f"{side}{m}{j}{i}{k}", centre, rotation))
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


def board_poses(board: Board, model: HeadModel, aim: Aim = NO_AIM,
                places: Sequence[float] = GRID) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(name, centre of the corner grid in the world [mm], rotation) of each view; the
    single views aimed off by ``aim`` (see :func:`measure_aim`), at ``places`` (each
    both a column and a row, as fractions of the image; fewer than :data:`GRID`'s is an
    operator who leaves part of the image out)."""
    return _single_views(board, model, aim, places) + _pair_views(board, model)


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


def _shots(board: Board, model: HeadModel, build: Callable[..., Any],
           places: Sequence[float] = GRID) -> Iterator[Shot]:
    from headd.sim.scene import Chessboard, chessboard_scene

    target = Chessboard(board.columns, board.rows, board.square_mm)
    _, centre, rotation = _pair_views(board, model)[0]            # straight on
    with build(chessboard_scene(target, centre, rotation), model) as rig:
        aim = measure_aim(rig.cameras.grab(), board, model, centre)
        for name, centre, rotation in board_poses(board, model, aim, places):
            rig.show(chessboard_scene(target, centre, rotation))
            frame = rig.cameras.grab()
            yield name, frame.left, frame.right


def from_simulator(unit: int, board: Board, model: HeadModel,
                   progress: Callable[[str], None], watch: Watch | None = None,
                   places: Sequence[float] = GRID) -> tuple[list[View], tuple[int, int]]:
    """The views of the simulated ``unit``'s board poses (at ``places``:
    :func:`board_poses`), each told to ``watch``."""
    build = rig_builder(unit)
    progress(f"simulated unit {unit}: the board of {board.describe()} at up to "
             f"{pose_count(board, model, places)} poses (those that fit the images as aimed)")
    # Each single view is for one camera; the other's image mostly lacks the board, and a
    # simulated board is sharp: the fast check alone decides (detect).
    return measure(_shots(board, model, build, places), board, watch, exhaustive=False)


def pose_count(board: Board, model: HeadModel, places: Sequence[float] = GRID) -> int:
    """How many board poses the script has at most (as the nominal model aims them)."""
    return len(board_poses(board, model, places=places))
