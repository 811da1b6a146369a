"""The dense map's finest-level checks and mends (vision.consistency, vision.spans) and
its shorter retry, on synthetic pairs made like the real ones that need them: a
chessboard's flat squares on a slanted plane, an occluding box, a flat patch across a
depth edge."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np

from headd.vision import DEFAULT_PARAMS, disparity_map
from headd.vision.spans import fill_flat_spans

SHAPE = (256, 256)


def _grid() -> tuple[np.ndarray, np.ndarray]:
    h, w = SHAPE
    return np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))


def _render(left: np.ndarray, disparity: np.ndarray, seed: int = 0) -> tuple[np.ndarray,
                                                                            np.ndarray]:
    """The pair a camera would give of ``left`` seen at ``disparity`` (x_left - x_right):
    the right image at column x shows the left one's x + d (d taken at the right image's
    column: two fixed-point steps), both blurred like a lens and with sensor noise."""
    xs, ys = _grid()
    d = disparity
    for _ in range(2):
        d = cv2.remap(disparity, xs + d, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    right = cv2.remap(left, xs + d, ys, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
    rng = np.random.default_rng(seed)
    out = []
    for image in (left, right):
        image = cv2.GaussianBlur(image, (0, 0), 0.8) + rng.normal(0, 1.0, SHAPE)
        out.append(np.clip(np.rint(image), 0, 255).astype(np.uint8))
    return out[0], out[1]


def _board(square: int) -> np.ndarray:
    xs, ys = _grid()
    cells = (xs // square + ys // square) % 2
    return np.where(cells > 0, 220.0, 40.0).astype(np.float32)


def _slanted(slope_x: float, slope_y: float) -> np.ndarray:
    xs, ys = _grid()
    return (slope_x * (xs - 128) + slope_y * (ys - 128)).astype(np.float32)


def _interior(square: int, margin: int) -> np.ndarray:
    """Inside the squares, ``margin`` px from their edges (where nothing is measured)."""
    xs, ys = _grid()
    inside = (xs % square >= margin) & (xs % square < square - margin)
    inside &= (ys % square >= margin) & (ys % square < square - margin)
    centre = np.zeros(SHAPE, bool)
    centre[64:192, 64:192] = True
    return inside & centre


def test_a_chessboards_flat_squares_are_filled_on_its_slanted_plane():
    truth = _slanted(0.08, 0.05)
    left, right = _render(_board(24), truth)
    d, valid = disparity_map(left, right)
    inside = _interior(24, 6)
    assert valid[inside].mean() > 0.8
    assert np.median(np.abs(d - truth)[inside & valid]) < 0.15
    assert np.mean(np.abs(d - truth)[inside & valid] > 1.0) < 0.01
    # Without the spans the phase measures the squares' vertical edges only.
    _, measured = disparity_map(left, right, params=replace(DEFAULT_PARAMS, fill_span_px=0))
    assert measured[inside].mean() < 0.1


def test_a_span_across_a_depth_edge_steeper_than_a_slanted_surface_is_not_filled():
    # A flat patch (one grey) whose left half lies at 0 px and right half at 16 px, a
    # textured surround on each side at its own depth: the line between the surround's
    # two edges would lie between the depths, nowhere right. (A smaller step across a
    # flat patch is what a slanted surface also gives: that is filled; docs/vision.md.)
    h, w = SHAPE
    rng = np.random.default_rng(3)
    texture = cv2.GaussianBlur(rng.uniform(0, 255, SHAPE).astype(np.float32), (0, 0), 1.5)
    texture = cv2.normalize(texture, None, 20, 235, cv2.NORM_MINMAX)
    left = texture.copy()
    left[:, 96:160] = 128.0
    truth = np.where(np.arange(w)[None, :] < 128, 0.0, 16.0).astype(np.float32)
    truth = np.broadcast_to(truth, SHAPE).copy()
    left_u8, right_u8 = _render(left, truth)
    d, valid = disparity_map(left_u8, right_u8)
    patch = np.zeros(SHAPE, bool)
    patch[64:192, 100:156] = True
    wrong = valid & patch & (np.abs(d - truth) > 1.0)
    assert wrong.sum() <= 0.02 * patch.sum()


def test_the_left_right_check_drops_what_only_the_left_camera_sees():
    # A textured box at +8 px before a textured wall at 0: the strip of wall just left of
    # the box is hidden from the right camera.
    rng = np.random.default_rng(5)
    wall = cv2.GaussianBlur(rng.uniform(0, 255, SHAPE).astype(np.float32), (0, 0), 1.2)
    box = cv2.GaussianBlur(rng.uniform(0, 255, SHAPE).astype(np.float32), (0, 0), 1.2)
    on_box = np.zeros(SHAPE, bool)
    on_box[64:192, 120:200] = True
    left = np.where(on_box, box, wall).astype(np.float32)
    truth = np.where(on_box, 8.0, 0.0).astype(np.float32)
    # The right image: the wall where the box is not, the box shifted left by 8.
    xs, ys = _grid()
    box_r = np.zeros(SHAPE, bool)
    box_r[64:192, 112:192] = True
    right = np.where(box_r, cv2.remap(box, xs + 8, ys, cv2.INTER_LINEAR), wall)
    rng2 = np.random.default_rng(6)
    pair = [np.clip(np.rint(cv2.GaussianBlur(im.astype(np.float32), (0, 0), 0.8)
                            + rng2.normal(0, 1.0, SHAPE)), 0, 255).astype(np.uint8)
            for im in (left, right)]
    hidden = np.zeros(SHAPE, bool)
    hidden[70:186, 112:120] = True         # wall seen by the left camera only
    checked, valid = disparity_map(*pair)
    _, unchecked = disparity_map(*pair, params=replace(DEFAULT_PARAMS, consistency_px=0.0,
                                                       fill_span_px=0))
    assert valid[hidden].mean() < 0.5 * max(unchecked[hidden].mean(), 0.05)
    seen = np.zeros(SHAPE, bool)
    seen[70:186, 30:100] = True
    assert valid[seen].mean() > 0.5
    assert np.median(np.abs(checked - truth)[seen & valid]) < 0.1


def test_a_repeated_pattern_the_coarse_levels_alias_is_measured_over_fewer_levels():
    # Squares of 40 px: at the 16x16 level a period of 5 px, which the coarsest phase
    # locks onto wrongly; a descent of 3 levels does not.
    truth = _slanted(0.06, -0.04)
    left, right = _render(_board(40), truth, seed=2)
    d, valid = disparity_map(left, right)
    centre = np.zeros(SHAPE, bool)
    centre[64:192, 64:192] = True
    assert valid[centre].mean() > 0.5
    assert np.median(np.abs(d - truth)[centre & valid]) < 0.2


def test_flat_spans_are_the_lines_between_their_measured_ends_only_where_flat():
    d = np.zeros((3, 16), np.float32)
    measured = np.zeros((3, 16), bool)
    textured = np.zeros((3, 16), bool)
    # Row 0: measured at 1 (2.0) and 9 (4.0), flat between: the line.
    d[0, 1], d[0, 9] = 2.0, 4.0
    measured[0, [1, 9]] = True
    d[0, 2:9] = 3.0                      # the descent's estimate between: agrees
    # Row 1: texture at 6, beyond the reach of either end's edge: not filled.
    d[1, 1], d[1, 12] = 2.0, 4.0
    measured[1, [1, 12]] = True
    textured[1, 6] = True
    d[1, 2:12] = 3.0
    # Row 2: ends 20 px apart in disparity over 8 px: two surfaces, not filled.
    d[2, 1], d[2, 9] = 2.0, 22.0
    measured[2, [1, 9]] = True
    params = replace(DEFAULT_PARAMS, fill_agreement_px=100.0)
    filled, valid = fill_flat_spans(d, measured, textured, params)
    assert valid[0, 1:10].all() and not valid[0, [0, 10, 11, 15]].any()
    assert np.allclose(filled[0, 1:10], np.linspace(2.0, 4.0, 9))
    assert valid[1].sum() == 2 and valid[2].sum() == 2
    assert np.array_equal(filled[1:], d[1:])
