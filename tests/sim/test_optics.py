"""A unit's optics: a board's 4 x 4-sampled image is drawn and remapped only where the
board can reach, and that part is the whole canvas's image there, pixel for pixel."""

from __future__ import annotations

import numpy as np
import pytest

from headd.calibration.board import Board
from headd.calibration.simulated import board_poses
from headd.drivers.model import AXIS_NAMES, KIEL
from headd.sim.optics import UnitOptics, motion_blur
from headd.sim.scene import Chessboard, chessboard_scene, head_board_scene
from headd.sim.true_kinematics import true_camera_poses
from headd.sim.unit import draw_unit

BOARD = Board(9, 6, 25.0)
HOME = dict.fromkeys(AXIS_NAMES, 0.0)


@pytest.fixture(scope="module")
def optics() -> UnitOptics:
    return UnitOptics(KIEL, draw_unit(1, KIEL))


def whole_canvas(optics: UnitOptics, side: int, scene, joints, blur=None) -> np.ndarray:
    """The image as drawn before windows: the whole canvas, blurred, through the lens."""
    imaging = optics.renderers(scene)[side]
    canvas = imaging.renderer.render(true_camera_poses(KIEL, optics.unit, joints)[side])
    if blur is not None:
        canvas = motion_blur(canvas, blur)
    return imaging.lens.apply(canvas)


def views(names: tuple[str, ...]):
    poses = {name: (centre, rotation) for name, centre, rotation in board_poses(BOARD, KIEL)}
    target = Chessboard(BOARD.columns, BOARD.rows, BOARD.square_mm)
    return [chessboard_scene(target, *poses[name]) for name in names]


@pytest.mark.parametrize("name", ["left0000", "left1024", "right1201", "both02"])
def test_a_boards_image_is_the_whole_canvas_image_pixel_for_pixel(optics, name):
    """Views that cut the board at the image's edges (left1024, both02's right camera),
    and one whose board a camera sees only in part: every pixel as the whole canvas has
    it, and no more than the board's part of the canvas drawn."""
    (scene,) = views((name,))
    drawn = optics.draw(optics.renderers(scene), HOME, noise=False)
    for side in (0, 1):
        sensor = optics.sensors[side]
        expected = sensor.apply(whole_canvas(optics, side, scene, HOME), noise=False)
        assert np.array_equal(drawn[side], expected)
    imaging = optics.renderers(scene)[0]
    pose = true_camera_poses(KIEL, optics.unit, HOME)[0]
    extent = imaging.renderer.extent(pose)
    box, window = imaging.lens.part(extent)
    (cw, ch), (w, h) = imaging.lens.canvas_size, imaging.lens.sensor_size
    assert (window[2] - window[0]) * (window[3] - window[1]) < cw * ch
    assert (box[2] - box[0]) * (box[3] - box[1]) <= w * h
    part = imaging.renderer.render(pose, window)
    whole = imaging.renderer.render(pose)
    assert np.array_equal(part, whole[window[1]:window[3], window[0]:window[2]])


def test_a_blurred_boards_image_is_the_whole_canvas_image_blurred(optics):
    """The head calibration's board while pan turns: the window grows by the blur."""
    joints = dict(HOME, pan=-8.0)
    motion = (dict(joints, pan=-8.4), dict(joints, pan=-7.6))
    scene = head_board_scene()
    drawn = optics.draw(optics.renderers(scene), joints, motion, noise=False)
    for side in (0, 1):
        poses = [true_camera_poses(KIEL, optics.unit, m)[side] for m in motion]
        turn = poses[1].rotation @ poses[0].rotation[2]
        cam = optics.unit.camera(("left", "right")[side])
        n = optics.renderers(scene)[side].lens.samples
        blur = (cam.fx * turn[0] / turn[2] * n, cam.fy * turn[1] / turn[2] * n)
        assert abs(blur[0]) > 5                     # a blur of many canvas pixels
        expected = whole_canvas(optics, side, scene, joints, blur)
        assert np.array_equal(drawn[side], optics.sensors[side].apply(expected, noise=False))


def test_a_camera_that_sees_no_board_sees_the_background(optics):
    """Turned away from the board: nothing drawn, the background alone, as before."""
    joints = dict(HOME, pan=60.0)
    scene = head_board_scene()
    drawn = optics.draw(optics.renderers(scene), joints, noise=False)
    for side in (0, 1):
        imaging = optics.renderers(scene)[side]
        assert imaging.renderer.extent(true_camera_poses(KIEL, optics.unit, joints)[side]) \
            is None
        expected = whole_canvas(optics, side, scene, joints)
        assert (expected == scene.background).all()
        assert np.array_equal(drawn[side], optics.sensors[side].apply(expected, noise=False))
