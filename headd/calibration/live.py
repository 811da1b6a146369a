"""Calibrating from live cameras: an operator moves the board, and a pair is taken whenever
the board is seen whole in both images, sharp, and somewhere new — with progress on
stderr (views taken, how much of each image the board has covered)."""

from __future__ import annotations

import time
from collections.abc import Callable

import cv2
import numpy as np

from headd.calibration.board import Board, edge_width
from headd.calibration.errors import CalibrationError
from headd.calibration.images import image_size, view_of
from headd.calibration.solve import MIN_VIEWS, View
from headd.drivers.interface import StereoCamera

MAX_EDGE_PX = 4.0        # edges wider than this are blurred (sharp ones: 2-3.5 px)
NEW_FRACTION = 0.02      # a view whose corners all lie this close (of the image diagonal,
                         # 14 px at 512x480) to an earlier one's adds nothing; a board
                         # tilted 40 deg more moves its edges by about 20 px
GRID = 4                 # coverage is also told in cells of a GRID x GRID grid
_MASK_SCALE = 4          # coverage masks at a quarter of the resolution


class Collector:
    """Decides which grabs to keep, and keeps the coverage of both images."""

    def __init__(self, board: Board, size: tuple[int, int]) -> None:
        self.board, self.size = board, size
        self.views: list[View] = []
        w, h = size
        self._masks = [np.zeros((h // _MASK_SCALE + 1, w // _MASK_SCALE + 1), np.uint8)
                       for _ in range(2)]
        self._cells = [np.zeros((GRID, GRID), bool) for _ in range(2)]

    def offer(self, left: np.ndarray, right: np.ndarray) -> tuple[View | None, str]:
        """The view of this pair if it is kept (else None), and why not."""
        if image_size(left) != self.size or image_size(right) != self.size:
            raise CalibrationError(f"image sizes differ: the cameras gave "
                                   f"{image_size(left)} and {image_size(right)}, expected "
                                   f"{self.size}")
        view = view_of(f"{len(self.views) + 1:02d}", left, right, self.board)
        if not view.both:
            return None, "board not seen whole in both images"
        widths = [edge_width(im, self.board, c) for im, c in ((left, view.left),
                                                               (right, view.right))]
        if max(widths) > MAX_EDGE_PX:
            return None, f"blurred (edges {max(widths):.1f} px wide, at most {MAX_EDGE_PX:g})"
        near = NEW_FRACTION * float(np.hypot(*self.size))
        for taken in self.views:
            moved = np.linalg.norm(view.left - taken.left, axis=1).max()   # type: ignore
            if moved < near:
                return None, f"too like view {taken.name}"
        self.views.append(view)
        for k, corners in enumerate((view.left, view.right)):
            hull = cv2.convexHull((corners / _MASK_SCALE).astype(np.int32))  # type: ignore
            cv2.fillConvexPoly(self._masks[k], hull, 1)
            cells = (corners * GRID / np.array(self.size)).astype(int)       # type: ignore
            cells = np.clip(cells, 0, GRID - 1)
            self._cells[k][cells[:, 1], cells[:, 0]] = True
        return view, ""

    def coverage(self) -> tuple[float, float]:
        """The fraction of each image the boards taken have covered."""
        return tuple(float(m.mean()) for m in self._masks)      # type: ignore[return-value]

    def status(self, wanted: int) -> str:
        (cl, cr), (gl, gr) = self.coverage(), (int(c.sum()) for c in self._cells)
        return (f"views {len(self.views)}/{wanted}; coverage left {100 * cl:.0f} % "
                f"({gl}/{GRID * GRID} cells), right {100 * cr:.0f} % ({gr}/{GRID * GRID} cells)")


def collect(cameras: StereoCamera, board: Board, progress: Callable[[str], None], *,
            views: int, seconds: float | None = None,
            clock: Callable[[], float] = time.monotonic) -> tuple[list[View], tuple[int, int]]:
    """Grab until ``views`` pairs are kept, ``seconds`` have passed or Ctrl-C; the views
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


def from_config(config: object, board: Board, progress: Callable[[str], None], *,
                views: int, seconds: float | None = None) -> tuple[list[View], tuple[int, int]]:
    """Views from the live cameras of ``config`` (its raw frames, uncalibrated). The
    motion controller is opened only for simulated cameras, which render from its axes:
    a real head's line stays free, and its axes are not touched."""
    from headd.backends import make_cameras, make_motion

    motion = make_motion(config)                                     # type: ignore[arg-type]
    simulated = config.cameras.backend == "sim"                      # type: ignore[attr-defined]
    if simulated:
        motion.open()
    try:
        cameras = make_cameras(config, motion, calibrated=False)     # type: ignore[arg-type]
        if cameras is None:
            raise CalibrationError('the config has no cameras (cameras.backend = "none")')
        with cameras:
            progress(f"grabbing from the {cameras.backend_name} cameras; move the board of "
                     f"{board.describe()} through their views")
            return collect(cameras, board, progress, views=views, seconds=seconds)
    finally:
        if simulated:
            motion.close()
