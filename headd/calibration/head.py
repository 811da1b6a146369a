"""``headd calibrate head``: the head moves through a set of poses while both calibrated
cameras watch a board standing still at a known pose before the base; the corners at
each encoder reading go to the fit (:mod:`headd.calibration.headfit`).

The poses (:data:`POSES`) move every axis on its own and together: pan at three places,
tilt at two, and each vergence at two angles with the other still, so that each
parameter changes the corners in its own way (the fit checks it). With the board 1 m
ahead they keep it whole in both images on a unit whose zeros and mountings are off by
the simulator's tolerances (2 deg, 1.5 deg): each camera turns up to 13 deg from the
board, whose half-width is 7 deg, in a half-field of 20 deg.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from headd.calibration.board import Board, detect
from headd.calibration.errors import CalibrationError
from headd.calibration.headfit import BOARD_DISTANCE_MM, HeadView, board_corners, predict
from headd.calibration.solve import Calibration
from headd.drivers.errors import HeadError, LimitError
from headd.drivers.interface import MotionController, StereoCamera, check_soft_limit
from headd.drivers.kinematics import NOMINAL
from headd.drivers.model import AXIS_NAMES, AxisSpec, HeadModel

Pose = dict[str, float]
MIN_POSES = 8                    # the fit has 20 parameters; a pose gives a few each
GRABS = 4                        # frames grabbed at each pose; the last is used (latency)

POSES: tuple[Pose, ...] = tuple(
    dict(zip(AXIS_NAMES, (pan, tilt, lv, rv), strict=True))
    for pan, tilt, (lv, rv) in itertools.product(
        (-4.0, 0.0, 4.0), (-9.0, 9.0), ((2.0, 2.0), (9.0, 9.0), (2.0, 9.0), (9.0, 2.0))))


def read_poses(path: str | Path) -> list[Pose]:
    """Poses from a text file: four encoder readings a line (pan tilt left_vergence
    right_vergence, degrees); ``#`` starts a comment."""
    from headd.config.files import bad_byte, read_text_file

    poses = []
    try:
        lines = read_text_file(path).splitlines()
    except OSError as err:
        raise CalibrationError(f"cannot read poses {path}: {err.strerror or err}") from None
    except UnicodeDecodeError as err:
        raise CalibrationError(f"cannot read poses {path}: not UTF-8 text "
                               f"({bad_byte(err)})") from None
    for n, line in enumerate(lines, 1):
        words = line.split("#", 1)[0].split()
        if not words:
            continue
        try:
            values = [float(w) for w in words]
        except ValueError:
            values = []
        if len(values) != 4 or not all(np.isfinite(values)):
            raise CalibrationError(f"poses {path} line {n}: {line.strip()!r} is not four "
                                   "numbers (pan tilt left_vergence right_vergence, deg)")
        poses.append(dict(zip(AXIS_NAMES, values, strict=True)))
    return poses


def check_poses(poses: Sequence[Pose]) -> None:
    """Refuse too few poses for the head's fit (those beyond a soft limit are refused by
    :func:`from_config` and :func:`from_simulator`, the calibration's and the check's
    alike, before anything moves)."""
    if len(poses) < MIN_POSES:
        raise CalibrationError(f"{len(poses)} poses are too few for the head's fit: give at "
                               f"least {MIN_POSES}, moving each axis on its own")


def check_limits(poses: Sequence[Pose], model: HeadModel) -> None:
    """Refuse a pose beyond a soft limit: before anything moves, so that a head is not
    homed and moved through the poses before it for the driver to refuse it."""
    for pose in poses:
        for name, value in pose.items():
            try:
                check_soft_limit(model.axis(name), value)
            except LimitError as err:
                raise CalibrationError(f"pose {describe(pose)}: {err}") from None


def describe(pose: Pose) -> str:
    return "(" + ", ".join(f"{pose[a]:g}" for a in AXIS_NAMES) + ")"


def orient(corners: np.ndarray, expected: np.ndarray) -> np.ndarray:
    """``corners`` in the order of ``expected``: a board of unequal sides is found in
    one of two orders, half a turn apart."""
    flipped = corners[::-1]
    if np.nanmean(np.linalg.norm(flipped - expected, axis=1)) < \
            np.nanmean(np.linalg.norm(corners - expected, axis=1)):
        return flipped
    return corners


def _at_count(spec: AxisSpec, deg: float) -> float:
    """``deg`` at the nearest whole count that is within the soft limits (a pose at a
    limit is not rounded beyond it)."""
    at = spec.nearest_count_deg(deg)
    if spec.within_limits(at):
        return at
    counts = spec.to_counts(deg)
    inside = [d for d in (spec.to_deg(math.floor(counts)), spec.to_deg(math.ceil(counts)))
              if spec.within_limits(d)]
    return min(inside, key=lambda d: abs(d - deg)) if inside else deg


def capture(motion: MotionController, cameras: StereoCamera, poses: Sequence[Pose],
            board: Board, model: HeadModel, progress: Callable[[str], None],
            distance_mm: float = BOARD_DISTANCE_MM,
            pose_progress: Callable[[str], None] | None = None) -> list[HeadView]:
    """Move to each pose, read the encoders, find the board in both (remapped) images;
    a line a pose to ``pose_progress`` (default ``progress``)."""
    world = board_corners(board, distance_mm)
    views = []
    start = time.monotonic()
    for n, pose in enumerate(poses, 1):
        # At whole counts: between two, a servo holding its encoder leaves the shaft up to
        # half a count from the reading (0.09 deg on the humanoid head, 0.5 px), a
        # different error at each pose, which the fit would take for kinematics.
        motion.move({name: _at_count(model.axis(name), deg) for name, deg in pose.items()})
        motion.wait_in_position()
        for _ in range(GRABS):
            frame = cameras.grab()
        joints = {name: s.position_deg for name, s in motion.read_state().items()}
        found = []
        for side, image, expected in zip(("left", "right"), (frame.left, frame.right),
                                         predict(model, NOMINAL, joints, world), strict=True):
            corners = detect(image, board)
            if corners is None:
                raise CalibrationError(
                    f"the {side} camera does not see the whole board, sharp, at pose {n} "
                    f"{describe(pose)}: stand the board {distance_mm:g} mm straight ahead "
                    f"of the base, facing it and lit evenly, or leave that pose out "
                    f"(--poses)")
            found.append(orient(corners.astype(float), expected))
        views.append(HeadView(joints, found[0], found[1]))
        (pose_progress or progress)(f"pose {n}/{len(poses)} {describe(pose)}: board seen "
                                    f"by both "
                 f"({time.monotonic() - start:.1f} s)")
    return views


def stop_and_close(motion: MotionController, progress: Callable[[str], None],
                   ended_early: bool) -> None:
    """Stop the axes and close the controller; when the poses ended early (an error, a
    signal), say that the axes stopped, or why they could not be."""
    try:
        motion.stop()
        if ended_early:
            progress("stopped the axes")
    except HeadError as err:       # the error that ended the poses is the one to say
        progress(f"could not stop the axes: {err}")
    finally:
        motion.close()


def from_simulator(unit: int, calibration: Calibration, model: HeadModel,
                   poses: Sequence[Pose], progress: Callable[[str], None],
                   distance_mm: float = BOARD_DISTANCE_MM,
                   bump: tuple[str, float] | None = None,
                   pose_progress: Callable[[str], None] | None = None) -> list[HeadView]:
    """The views of the simulated ``unit`` with its board standing ``distance_mm``
    straight ahead of the base, through the cameras calibrated by ``calibration``;
    ``bump``: (side, deg) a camera knocked round on its mounting first; a line a pose
    to ``pose_progress`` (:func:`capture`)."""
    from headd.calibration.camera import CalibratedStereoCamera
    from headd.calibration.simulated import rig_builder
    from headd.sim.scene import Chessboard, head_board_scene

    check_limits(poses, model)
    board = calibration.board
    scene = head_board_scene(Chessboard(board.columns, board.rows, board.square_mm),
                             distance_mm)
    progress(f"simulated unit {unit}: the board of {board.describe()} {distance_mm:g} mm "
             f"ahead of the base, {len(poses)} poses")
    with rig_builder(unit)(scene, model) as rig:
        if bump is not None:
            rig.cameras.bump(*bump)
        # The raw cameras' frames, not turned by a head calibration already in the file:
        # the fit measures the mountings, and a check compares with them.
        cameras = CalibratedStereoCamera(rig.cameras, replace(calibration, kinematics=None),
                                         model.camera)
        return capture(rig.motion, cameras, poses, board, model, progress, distance_mm,
                       pose_progress)


def check_simulated_board(config: Any, distance_mm: float) -> None:
    """A config's simulated cameras show the board only in their 'board' scene, and only
    where it stands there: refuse anything else before the head moves."""
    from headd.sim.scene import HEAD_BOARD_DISTANCE_MM

    if config.cameras.backend != "sim":
        return
    if config.cameras.scene != "board":
        raise CalibrationError(f"the simulated cameras show the {config.cameras.scene!r} "
                               "scene: set [cameras] scene = \"board\" (the board standing "
                               "where calibrate head expects it), or give --unit N")
    if abs(distance_mm - HEAD_BOARD_DISTANCE_MM) > 1e-6:
        raise CalibrationError(f"--board-distance {distance_mm:g}: the simulated 'board' "
                               f"scene stands it {HEAD_BOARD_DISTANCE_MM:g} mm ahead; give "
                               "--unit N for another distance")


HOME_TIMEOUT_S = 120.0           # a real head's axes find their switches within this


def from_head(head: Any, calibration: Calibration, poses: Sequence[Pose],
              progress: Callable[[str], None], distance_mm: float = BOARD_DISTANCE_MM,
              name: str = "", pose_progress: Callable[[str], None] | None = None
              ) -> list[HeadView]:
    """The views of a head (:func:`headd.assembly.assemble`'s, raw: ``calibrated``
    false; not yet opened), named ``name``: the axes homed, then moved through ``poses``
    with the board standing ``distance_mm`` straight ahead of the base (the operator set
    it there), the raw frames remapped by ``calibration``'s cameras. Every pose is
    checked against the soft limits first. The axes are stopped and the head closed at
    the end, however it ends: for a signal, within
    :func:`headd.cli.signals.stopping_on_signals`."""
    from headd.calibration.camera import CalibratedStereoCamera

    model, motion = head.model, head.motion
    check_limits(poses, model)
    if head.cameras is None:
        raise CalibrationError('the config has no cameras (cameras.backend = "none")')
    head.open(cameras=False)
    ended_early = True
    try:
        progress(f"homing the axes of head {name!r} ({motion.backend_name} controller)")
        motion.activate()
        motion.home()
        motion.wait_homed(timeout_s=HOME_TIMEOUT_S)
        head.open()                       # the cameras, once the axes are homed
        progress(f"the board of {calibration.board.describe()} {distance_mm:g} mm ahead of "
                 f"the base, {len(poses)} poses")
        cameras = CalibratedStereoCamera(head.cameras, replace(calibration, kinematics=None),
                                         model.camera)
        views = capture(motion, cameras, poses, calibration.board, model, progress,
                        distance_mm, pose_progress)
        ended_early = False
        return views
    finally:
        try:
            stop_and_close(motion, progress, ended_early)
        finally:
            head.close()


CHECK_POSES: tuple[Pose, ...] = (*POSES[::5], POSES[-1])   # six: every axis at both ends
CHECK_FLOOR_PX = 0.15                           # corner noise, whatever the fit's residual
CHECK_FACTOR = 3.0


def check(calibration: Calibration, model: HeadModel, views: Sequence[HeadView]) -> dict:
    """Whether the stored calibration still predicts fresh views: their corners' RMS
    against what its kinematics say, beside the calibration's own residual."""
    from headd.calibration.headfit import board_corners, predict

    head = calibration.kinematics
    world = board_corners(calibration.board, head.board_distance_mm)
    per_side: dict[str, list[np.ndarray]] = {"left": [], "right": []}
    for view in views:
        left, right = predict(model, head.kinematics, view.joints, world)
        per_side["left"].append(np.linalg.norm(left - view.left, axis=1))
        per_side["right"].append(np.linalg.norm(right - view.right, axis=1))
    rms = {side: float(np.sqrt(np.mean(np.concatenate(d) ** 2))) for side, d in per_side.items()}
    both = float(np.sqrt((rms["left"] ** 2 + rms["right"] ** 2) / 2))
    limit = max(CHECK_FLOOR_PX, CHECK_FACTOR * head.residual_px)
    return {"holds": both <= limit, "residual_px": both,
            "off": [side for side in ("left", "right") if rms[side] > limit],
            "left_rms_px": rms["left"],
            "right_rms_px": rms["right"], "limit_px": limit,
            "calibrated_residual_px": head.residual_px, "poses": len(views),
            "calibrated": head.date}
