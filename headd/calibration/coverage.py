"""How much of each camera's image the boards of a camera calibration reached: the area
their corner grids covered and the cells of a :data:`GRID` x :data:`GRID` grid in which
some corner fell — the outer cells are where the lens distortion is largest, and a
camera whose views never reach one of its image's corners extrapolates its distortion
there (the verdict names it: :mod:`headd.calibration.verdict`). Kept as views come in,
told as a compact line, and drawn as a PNG."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from headd.calibration.errors import CalibrationError
from headd.calibration.solve import View
from headd.drivers.model import SIDES

# Coverage is told in cells of a GRID x GRID grid: a corner cell is an eighth of the
# width and height. The simulator's script reaches within 0.07-0.09 of them of each
# corner; boards held only at and right of the centre, 0.11-0.20 (of a 4x4 grid's
# quarter, even boards at the centre alone reached every corner cell).
GRID = 8
_MASK_SCALE = 4          # area masks at a quarter of the resolution
# The image's corner cells, by name: (row, column) in the grid.
CORNERS = {"top left": (0, 0), "top right": (0, GRID - 1),
           "bottom left": (GRID - 1, 0), "bottom right": (GRID - 1, GRID - 1)}


class Coverage:
    """Per camera, the area and the grid cells the views' boards reached."""

    def __init__(self, size: tuple[int, int]) -> None:
        self.size = size
        w, h = size
        self.masks = {s: np.zeros((h // _MASK_SCALE + 1, w // _MASK_SCALE + 1), np.uint8)
                      for s in SIDES}
        self.cells = {s: np.zeros((GRID, GRID), bool) for s in SIDES}
        self.views = {s: 0 for s in SIDES}
        self.both = 0

    @classmethod
    def of(cls, views: list[View], size: tuple[int, int]) -> Coverage:
        coverage = cls(size)
        for view in views:
            coverage.add(view)
        return coverage

    def add(self, view: View) -> None:
        """Count the corners of each camera that saw the board in ``view``."""
        self.both += view.both
        for side, corners in zip(SIDES, (view.left, view.right), strict=True):
            if corners is None:
                continue
            self.views[side] += 1
            hull = cv2.convexHull((corners / _MASK_SCALE).astype(np.int32))
            cv2.fillConvexPoly(self.masks[side], hull, 1)
            cells = np.clip((corners * GRID / np.array(self.size)).astype(int), 0, GRID - 1)
            self.cells[side][cells[:, 1], cells[:, 0]] = True

    def fraction(self, side: str) -> float:
        """The fraction of the camera's image the boards covered."""
        return float(self.masks[side].mean())

    def missing_corners(self, side: str) -> list[str]:
        """The image's corner cells no board of this camera reached, by name."""
        return [name for name, cell in CORNERS.items() if not self.cells[side][cell]]

    def line(self) -> str:
        """One compact line: views and each camera's coverage."""
        parts = [f"{side} {self.views[side]} views, {100 * self.fraction(side):.0f} % "
                 f"({int(self.cells[side].sum())}/{GRID * GRID} cells)" for side in SIDES]
        return f"coverage {'; '.join(parts)}; both {self.both} views"

    def to_json(self) -> dict:
        return {side: {"views": self.views[side], "fraction": round(self.fraction(side), 4),
                       "cells": self.cells[side].astype(int).tolist(),
                       "missing_corners": self.missing_corners(side)} for side in SIDES}

    def image(self) -> np.ndarray:
        """Both cameras' images side by side (BGR): the area the boards covered light,
        the grid's cells no board reached red, the grid drawn."""
        w, h = self.size
        panels = []
        for side in SIDES:
            panel = np.full((h, w, 3), 40, np.uint8)
            area = cv2.resize(self.masks[side], (w, h), interpolation=cv2.INTER_NEAREST)
            panel[area > 0] = (170, 170, 170)
            for row, col in zip(*np.nonzero(~self.cells[side]), strict=True):
                x0, y0 = col * w // GRID, row * h // GRID
                x1, y1 = (col + 1) * w // GRID, (row + 1) * h // GRID
                tint = panel[y0:y1, x0:x1].astype(int)
                panel[y0:y1, x0:x1] = ((tint + (0, 0, 255)) // 2).astype(np.uint8)
            for k in range(1, GRID):
                cv2.line(panel, (k * w // GRID, 0), (k * w // GRID, h - 1), (90, 90, 90), 1)
                cv2.line(panel, (0, k * h // GRID), (w - 1, k * h // GRID), (90, 90, 90), 1)
            cv2.putText(panel, f"{side}: {self.views[side]} views, "
                        f"{100 * self.fraction(side):.0f} %", (8, 22),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
            panels.append(panel)
        gap = np.full((h, 8, 3), 255, np.uint8)
        return np.hstack([panels[0], gap, panels[1]])

    def write_png(self, path: str | Path) -> Path:
        target = Path(path)
        if not cv2.imwrite(str(target), self.image()):
            raise CalibrationError(f"cannot write {target}")
        return target


def png_beside(out: str | Path) -> Path:
    """Where the coverage PNG of the calibration file ``out`` goes: beside it."""
    target = Path(out)
    return target.with_name(f"{target.stem}.coverage.png")


class CoverageWatch:
    """The coverage as views come in, told to a person: with ``verbose`` a line a view
    (where the board was found), else the compact :meth:`Coverage.line` after every
    ``every`` views and after the last (``status``: a transient line, which a terminal
    rewrites in place)."""

    def __init__(self, say: Callable[[str], None], status: Callable[[str], None], *,
                 verbose: bool = False, every: int = 1) -> None:
        self.say, self.status, self.verbose, self.every = say, status, verbose, max(1, every)
        self.coverage: Coverage | None = None
        self.count = 0

    def __call__(self, view: View, size: tuple[int, int]) -> None:
        if self.coverage is None:
            self.coverage = Coverage(size)
        self.coverage.add(view)
        self.count += 1
        if self.verbose:
            seen = [s for s, c in zip(SIDES, (view.left, view.right), strict=True)
                    if c is not None]
            self.say(f"view {self.count} {view.name!r}: board found in "
                     f"{' and '.join(seen) if seen else 'neither image'}")
        elif self.count % self.every == 0:
            self.status(f"{self.count} views: {self.coverage.line()}")

    def finish(self) -> None:
        """The coverage of all the views, unless the last status said it."""
        if self.coverage is None:
            return
        if self.verbose:
            self.say(f"{self.count} views: {self.coverage.line()}")
        elif self.count % self.every:
            self.status(f"{self.count} views: {self.coverage.line()}")


def no_watch(view: View, size: tuple[int, int]) -> None:
    """A watch that tells nothing."""
