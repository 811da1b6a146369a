"""Calibrating from live cameras: an operator moves the board, and a view is taken whenever
the board is seen whole and sharp in one image or both, somewhere new for that camera —
with progress on stderr (views taken, how much of each image the board has covered).

One camera's views count: the outer corners of each image, where the lens distortion is
largest and which pin its principal point down, are out of the other camera's view
(the simulated operator's script, headd.calibration.simulated, shows what they are
worth). The pair's extrinsics need views both cameras saw: at least 3."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from headd.calibration.board import Board, edge_width
from headd.calibration.coverage import GRID, Coverage
from headd.calibration.errors import CalibrationError
from headd.calibration.images import image_size, view_of
from headd.calibration.solve import MIN_VIEWS, View
from headd.drivers.interface import StereoCamera
from headd.drivers.model import SIDES

MAX_EDGE_PX = 4.0        # edges wider than this are blurred (sharp ones: 2-3.5 px)
NEW_FRACTION = 0.02      # a view whose corners all lie this close (of the image diagonal,
                         # 14 px at 512x480) to an earlier one's adds nothing; a board
                         # tilted 40 deg more moves its edges by about 20 px


class Collector:
    """Decides which grabs to keep, and keeps the coverage of both images."""

    def __init__(self, board: Board, size: tuple[int, int]) -> None:
        self.board, self.size = board, size
        self.views: list[View] = []
        self.coverage = Coverage(size)

    def offer(self, left: np.ndarray, right: np.ndarray) -> tuple[View | None, str]:
        """The view of this pair if it is kept (else None), and why not. A view keeps the
        corners of each camera that saw the board whole somewhere new for it."""
        if image_size(left) != self.size or image_size(right) != self.size:
            raise CalibrationError(f"image sizes differ: the cameras gave "
                                   f"{image_size(left)} and {image_size(right)}, expected "
                                   f"{self.size}")
        view = view_of(f"{len(self.views) + 1:02d}", left, right, self.board)
        found = {k: c for k, c in enumerate((view.left, view.right)) if c is not None}
        if not found:
            return None, "board not seen whole in either image"
        images = (left, right)
        widths = [edge_width(images[k], self.board, c) for k, c in found.items()]
        if max(widths) > MAX_EDGE_PX:
            return None, f"blurred (edges {max(widths):.1f} px wide, at most {MAX_EDGE_PX:g})"
        like = {k: self._like(k, c) for k, c in found.items()}
        new = {k: c for k, c in found.items() if like[k] is None}
        if not new:
            return None, f"too like view {next(iter(like.values()))}"
        view = View(view.name, new.get(0), new.get(1))
        self.views.append(view)
        self.coverage.add(view)
        return view, ""

    def _like(self, side: int, corners: np.ndarray) -> str | None:
        """The name of an earlier view whose corners in camera ``side`` are all near
        these (the view adds nothing there), or None."""
        near = NEW_FRACTION * float(np.hypot(*self.size))
        for taken in self.views:
            earlier = (taken.left, taken.right)[side]
            if earlier is not None and np.linalg.norm(corners - earlier, axis=1).max() < near:
                return taken.name
        return None

    def status(self, wanted: int) -> str:
        c = self.coverage
        cells = ", ".join(f"{side} {100 * c.fraction(side):.0f} % "
                          f"({int(c.cells[side].sum())}/{GRID * GRID} cells)" for side in SIDES)
        return (f"views {len(self.views)}/{wanted} (left {c.views['left']}, right "
                f"{c.views['right']}, both {c.both}); coverage {cells}")


def collect(cameras: StereoCamera, board: Board, progress: Callable[[str], None], *,
            views: int, seconds: float | None = None,
            clock: Callable[[], float] = time.monotonic) -> tuple[list[View], tuple[int, int]]:
    """Grab until ``views`` views are kept, ``seconds`` have passed or Ctrl-C; the views
    kept and the image size."""
    collector: Collector | None = None
    start = clock()
    last_reason = ""
    try:
        while collector is None or len(collector.views) < views:
            if seconds is not None and clock() - start > seconds:
                progress(f"stopped after {seconds:g} s")
                break
            frame = cameras.grab()
            if collector is None:
                collector = Collector(board, image_size(frame.left))
            view, reason = collector.offer(frame.left, frame.right)
            if view is not None:
                progress(f"view {view.name} taken; {collector.status(views)}")
            elif reason != last_reason:
                progress(reason)
            last_reason = reason
    except KeyboardInterrupt:
        progress("stopped (Ctrl-C)")
    if collector is None or len(collector.views) < MIN_VIEWS:
        taken = 0 if collector is None else len(collector.views)
        raise CalibrationError(f"{taken} views taken of the board of {board.describe()}: "
                               f"need at least {MIN_VIEWS}")
    return collector.views, collector.size


def from_head(head: Any, board: Board, progress: Callable[[str], None], *,
              views: int, seconds: float | None = None) -> tuple[list[View], tuple[int, int]]:
    """Views from the live cameras of a head (:func:`headd.assembly.assemble`'s, raw:
    ``calibrated`` false; not yet opened), closed at the end. Its motion controller is
    opened only for simulated cameras, which render from its axes: a real head's line
    stays free, and its axes are not touched."""
    cameras = head.cameras
    if cameras is None:
        raise CalibrationError('the config has no cameras (cameras.backend = "none")')
    with head.open(motion=cameras.backend_name == "sim"):
        progress(f"grabbing from the {cameras.backend_name} cameras; move the board of "
                 f"{board.describe()} through their views")
        return collect(cameras, board, progress, views=views, seconds=seconds)
