"""Figures are written whole or not at all, and a failure names the path and the reason.
Tests run as root, whom chmod does not stop: the unwritable places are a path under a
regular file and /sys."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from headd.experiments.plots import line_plot, polar_depth_plot
from headd.pictures import ImageWriteError, write_image


def test_a_figure_is_written_whole_and_leaves_no_temporary_file(tmp_path):
    image = np.arange(64, dtype=np.uint8).reshape(8, 8)
    path = write_image(tmp_path / "a.png", image)
    assert np.array_equal(cv2.imread(str(path), cv2.IMREAD_GRAYSCALE), image)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.png"]


@pytest.mark.parametrize("where,reason", [("under-a-file", "Not a directory"),
                                          ("/sys/headd-test.png", "Permission denied")])
def test_a_plot_that_cannot_be_written_says_where_and_why(tmp_path, where, reason):
    blocker = tmp_path / "plain-file"
    blocker.write_text("not a directory")
    path = str(blocker / "explore.png") if where == "under-a-file" else where
    with pytest.raises(ImageWriteError, match=f"^cannot write {path}: {reason}$"):
        polar_depth_plot([(0.0, 1500.0), (10.0, 1600.0)], path)
    with pytest.raises(ImageWriteError, match=f"^cannot write {path}: {reason}$"):
        line_plot({"a": ([0, 1], [1.0, 2.0])}, path, title="t", xlabel="x", ylabel="y")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plain-file"]


def test_a_plot_into_a_directory_or_of_an_unknown_format_is_refused(tmp_path):
    (tmp_path / "taken.png").mkdir()
    with pytest.raises(ImageWriteError, match="taken.png: Is a directory"):
        write_image(tmp_path / "taken.png", np.zeros((4, 4), np.uint8))
    with pytest.raises(ImageWriteError, match=r"no \.xyz writer"):
        write_image(tmp_path / "plot.xyz", np.zeros((4, 4), np.uint8))
    assert [p.name for p in tmp_path.iterdir()] == ["taken.png"]


def test_curves_with_nothing_measured_are_drawn_as_empty_axes(tmp_path):
    nan = float("nan")
    path = line_plot({"ours": ([300.0, 900.0], [nan, nan]), "none": ([], [])},
                     tmp_path / "empty.png", title="t", xlabel="x", ylabel="y")
    image = cv2.imread(str(path))
    assert image is not None and image.shape == (460, 760, 3) and (image < 255).any()
