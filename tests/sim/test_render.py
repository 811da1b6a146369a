"""The rendered cameras: geometry a disparity measurement can check, occlusion, textures."""

from __future__ import annotations

import numpy as np
import pytest

from headd.drivers.kinematics import CameraPose, camera_poses
from headd.drivers.model import HUMANOID, KIEL
from headd.sim.backend import SimStereoCamera
from headd.sim.clock import SimClock
from headd.sim.mechanics import SimHead
from headd.sim.render import Renderer
from headd.sim.scene import (
    Scene,
    Surface,
    box,
    build_scene,
    linear_unit_scene,
    plane_scene,
    rail_objects,
    rectangle,
)
from headd.vision import disparity_map

ZERO = {"pan": 0.0, "tilt": 0.0, "left_vergence": 0.0, "right_vergence": 0.0}


@pytest.mark.parametrize("distance", [2500.0, 4000.0])
def test_parallel_cameras_render_the_disparity_of_the_plane(distance):
    """The vision measures B f / Z on the rendered pair: renderer, kinematics and the
    disparity's sign agree with each other."""
    renderer = Renderer(plane_scene(distance), KIEL.camera)
    left, right = (renderer.render(p) for p in camera_poses(KIEL, ZERO))
    d, ok = disparity_map(left, right)
    expected = KIEL.geometry.baseline_mm * KIEL.camera.focal_px / distance
    assert ok.mean() > 0.2
    assert float(np.median(d[ok])) == pytest.approx(expected, abs=0.1)


def test_nearer_surfaces_hide_farther_ones_whatever_the_order():
    rng = np.random.default_rng(0)
    wall = rectangle("wall", (-2000, 2000, 3000), (1, 0, 0), (0, -1, 0), 4000, 4000, "plain", rng)
    wall.texture[:] = 50
    wall.mips = []
    wall.__post_init__()
    front = box("box", (0, 0, 1500), (400, 400, 400), "plain", rng)
    for face in front:
        face.texture[:] = 220
        face.mips = []
        face.__post_init__()
    cam = KIEL.camera
    for surfaces in ([wall, *front], [*front, wall]):
        image = Renderer(Scene("t", surfaces), cam).render(camera_poses(KIEL, ZERO)[1])
        # The box (centre straight ahead of the cyclopean point) covers the right camera's
        # left of centre; far to the side only the wall is seen.
        assert image[int(cam.cy), int(cam.cx) - 40] == 220
        assert image[int(cam.cy), 5] == 50


def test_lab_scene_is_a_room_around_the_head():
    lab = build_scene("lab")
    origin = np.zeros(3)
    for az in (-60, -30, 0, 30, 60):
        rad = np.radians(az)
        hit = lab.ray_distance(origin, np.array([np.sin(rad), 0.0, np.cos(rad)]))
        assert hit is not None and 1800 < hit[0] < 7000, (az, hit)


def test_sim_camera_renders_the_actual_not_the_commanded_angles():
    clock = SimClock()
    head = SimHead(KIEL, clock)
    cams = SimStereoCamera(KIEL, head, build_scene("plane", distance_mm=2000.0), clock=clock)
    cams.open()
    before = cams.grab()
    head.by_name["right_vergence"].jog_to(5 * KIEL.axes["right_vergence"].counts_per_deg, 4)
    same_instant = cams.grab()                      # commanded, not yet moved
    assert np.array_equal(before.right, same_instant.right)
    clock.advance(1.0)
    assert not np.array_equal(before.right, cams.grab().right)
    assert same_instant.sequence == before.sequence + 1
    assert same_instant.t_left == same_instant.t_right == 0.0


def test_noise_and_blur_knobs():
    clock = SimClock()
    head = SimHead(KIEL, clock)
    scene = build_scene("plane", distance_mm=2000.0)
    clean = SimStereoCamera(KIEL, head, scene, clock=clock)
    noisy = SimStereoCamera(KIEL, head, scene, clock=clock, noise_sigma=5.0, blur_sigma=1.0)
    clean.open()
    noisy.open()
    a, b = clean.grab().left.astype(float), noisy.grab().left.astype(float)
    assert 2.0 < np.std(a - b) < 30.0


def test_the_board_scene_is_where_calibrate_head_expects_its_board():
    from headd.calibration.board import Board, detect, parse_pattern
    from headd.calibration.headfit import BOARD_DISTANCE_MM, board_corners, predict
    from headd.cli.calibrate import DEFAULT_PATTERN, DEFAULT_SQUARE_MM
    from headd.drivers.kinematics import NOMINAL
    from headd.sim.scene import HEAD_BOARD, HEAD_BOARD_DISTANCE_MM, build_scene

    assert HEAD_BOARD == (*parse_pattern(DEFAULT_PATTERN), DEFAULT_SQUARE_MM)
    assert HEAD_BOARD_DISTANCE_MM == BOARD_DISTANCE_MM
    # And the ideal head sees its corners where the head's fit puts them.
    board = Board(*HEAD_BOARD)
    joints = dict.fromkeys(KIEL.axes, 0.0)
    renderer = Renderer(build_scene("board"), KIEL.camera)
    for pose, expected in zip(camera_poses(KIEL, joints),
                              predict(KIEL, NOMINAL, joints, board_corners(board)), strict=True):
        image = renderer.render(pose)
        found = detect(image, board)
        assert found is not None
        if np.linalg.norm(found[0] - expected[0]) > np.linalg.norm(found[-1] - expected[0]):
            found = found[::-1]
        assert np.abs(found - expected).max() < 0.2


def test_a_far_texture_is_drawn_where_it_lies_whatever_its_size():
    """A texture seen at a coarse mip level lies where its texels are: each level is
    exactly half the one before (pyrDown's pixel j is centred on 2j), not the ratio of
    the levels' rounded sizes (375 texels, 188, 94: that stretched level 2 by 1/375, and
    put the far side of the texture a texel off)."""
    period, texel, distance, cols = 48, 4.0, 12000.0, 375     # one tile (TILE_MM)
    grating = 128 + 80 * np.cos(2 * np.pi * np.arange(cols) / period)
    texture = np.rint(np.tile(grating, (200, 1))).astype(np.uint8)
    x0 = -0.5 * cols * texel
    plane = Surface("grating", np.array([x0, 400.0, distance]), np.array([1.0, 0, 0]),
                    np.array([0, -1.0, 0]), cols * texel, 200 * texel, texture, texel)
    renderer = Renderer(Scene("grating", [plane]), KIEL.camera)
    assert 0.125 < renderer.fx * texel / distance < 0.25      # seen at level 2
    cy = int(renderer.cy)
    row = renderer.render(CameraPose(np.eye(3), np.zeros(3)))[cy - 15:cy + 15].mean(axis=0)
    # Each image column's texel, from the geometry; the grating's phase fitted there.
    col = ((np.arange(row.size) - renderer.cx) * distance / renderer.fx - x0) / texel
    for lo, hi in ((20, 170), (205, 355)):
        part = (col >= lo) & (col <= hi)
        phase = 2 * np.pi * col[part] / period
        basis = np.stack([np.ones_like(phase), np.cos(phase), np.sin(phase)], axis=1)
        _, c, s = np.linalg.lstsq(basis, row[part], rcond=None)[0]
        offset_texels = np.arctan2(s, c) * period / (2 * np.pi)
        assert abs(offset_texels) < 0.15, (lo, offset_texels)


def test_the_linear_units_scenes_share_one_wall_and_rail():
    """The linear unit carries its objects in front of one wall and rail: every scene of
    it draws the same tiles, made once (not cut and pyramided again per position), the
    wall, square to the head, in one piece; drawn in a colour scene, the grey wall stays
    grey and the object keeps its colour."""
    objects = rail_objects(0)
    near, far = linear_unit_scene(objects[0], 400.0), linear_unit_scene(objects[3], 1200.0)
    assert [t.name for t in near.tiles] == [objects[0].name, "wall", "rail[0,0]", "rail[0,1]"]
    assert all(a is b for a, b in zip(near.tiles[1:], far.tiles[1:], strict=True))
    assert near.colour and near.tiles[1].texture.ndim == 2
    image = Renderer(near, HUMANOID.camera).render(camera_poses(HUMANOID, ZERO)[1])
    wall = image[:40, :40].reshape(-1, 3).astype(int)              # above the object
    assert (wall == wall[:, :1]).all() and wall.std() > 3          # grey, textured
    cam = HUMANOID.camera
    centre = image[int(cam.cy) - 3:int(cam.cy) + 3, int(cam.cx) - 3:int(cam.cx) + 3]
    b, g, r = centre.reshape(-1, 3).mean(axis=0)
    assert r > b + 20 and r > g + 20                      # object 0: hue 0, red
