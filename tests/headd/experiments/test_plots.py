"""The polar depth plot (Hansen & Sommer Fig. 12) shows what it measured and the truth
where they agree, joins only points of one surface, and keeps its labels in the picture."""

from __future__ import annotations

import cv2
import numpy as np

from headd.experiments.plots import COLOURS, polar_depth_plot

RED = np.array(COLOURS[0])
LEGEND_ROWS = 70            # the title and the legend, above the plot


def _plot(tmp_path, measured, truth=()):
    img = cv2.imread(str(polar_depth_plot(measured, tmp_path / "polar.png", truth=truth)))
    return img[LEGEND_ROWS:]


def _red(img: np.ndarray) -> np.ndarray:
    return np.all(np.abs(img.astype(int) - RED) < 40, axis=2)


def _ink(img: np.ndarray) -> np.ndarray:
    return img.max(axis=2) < 160                  # darker than the grid


def _blobs(mask: np.ndarray) -> int:
    return cv2.connectedComponents(mask.astype(np.uint8))[0] - 1


def test_the_truth_shows_where_it_equals_the_measurement(tmp_path):
    points = [(-30.0, 3000.0), (0.0, 3000.0), (30.0, 3000.0)]
    with_truth, without = _plot(tmp_path, points, truth=points), _plot(tmp_path, points)
    # The truth adds ink the measurement alone has not, beside its dots and lines.
    added = (_ink(with_truth) & ~_red(with_truth)) & ~_ink(without)
    assert added.sum() > 3 * 20


def test_points_of_different_surfaces_are_not_joined(tmp_path):
    near = (0.0, 1000.0)
    step = _plot(tmp_path, [near, (20.0, 4000.0)])        # a wall behind a box's edge
    surface = _plot(tmp_path, [near, (20.0, 1050.0)])     # one surface
    assert _blobs(_red(step)) == 2, "the two dots stand apart, no line between them"
    assert _blobs(_red(surface)) == 1


def test_every_azimuth_label_is_inside_the_picture(tmp_path):
    """With a margin: the -90 label once began at the picture's left edge."""
    for z in (1000.0, 2500.0, 6000.0):
        ink = _plot(tmp_path, [(0.0, z)]).max(axis=2) < 230    # the labels' faint edges too
        assert not ink[:, :8].any() and not ink[:, -8:].any(), z
