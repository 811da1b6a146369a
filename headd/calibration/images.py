"""Views of the board: from a pair of images (any source), and from a directory of saved
pairs (``left<name>.<ext>`` beside ``right<name>.<ext>``)."""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import cv2
import numpy as np

from headd.calibration.board import Board, detect
from headd.calibration.errors import CalibrationError
from headd.calibration.solve import View

Watch = Callable[[View, tuple[int, int]], None]    # told each view and the image size

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".pnm",
                  ".webp")
_SIDE = re.compile(r"^(left|right)(.+)$")
Shot = tuple[str, np.ndarray, np.ndarray]           # (name, left image, right image)


def image_size(image: np.ndarray) -> tuple[int, int]:
    return image.shape[1], image.shape[0]


def view_of(name: str, left: np.ndarray, right: np.ndarray, board: Board,
            exhaustive: bool = True) -> View:
    """Find the board in both images of one grab (``exhaustive``: :func:`detect`'s)."""
    return View(name, detect(left, board, exhaustive), detect(right, board, exhaustive))


def measure(shots: Iterable[Shot], board: Board, watch: Watch | None = None,
            exhaustive: bool = True) -> tuple[list[View], tuple[int, int]]:
    """The views of ``shots`` and their one image size, each view told to ``watch`` as
    it is found (:class:`~headd.calibration.coverage.CoverageWatch`): a CalibrationError
    naming the first image whose size differs from the first left image's
    (``exhaustive``: :func:`~headd.calibration.board.detect`'s)."""
    views: list[View] = []
    size: tuple[int, int] | None = None
    first = ""
    for name, left, right in shots:
        for side, image in (("left", left), ("right", right)):
            here = image_size(image)
            if size is None:
                size, first = here, f"{side}{name}"
            elif here != size:
                raise CalibrationError(f"image sizes differ: {side}{name} is "
                                       f"{here[0]}x{here[1]}, {first} is {size[0]}x{size[1]}")
        view = view_of(name, left, right, board, exhaustive)
        views.append(view)
        if watch is not None:
            watch(view, size)
    if size is None:
        raise CalibrationError("no views to calibrate from")
    return views, size


def pairs_in(directory: str | Path) -> list[tuple[str, Path, Path]]:
    """(name, left file, right file) of the image pairs in ``directory``, by name."""
    folder = Path(directory)
    if not folder.is_dir():
        raise CalibrationError(f"--images {directory}: not a directory")
    sides: dict[str, dict[str, Path]] = {"left": {}, "right": {}}
    for path in folder.iterdir():
        match = _SIDE.match(path.stem)
        if match and path.suffix.lower() in IMAGE_SUFFIXES and path.is_file():
            side, name = match.groups()
            sides[side][name] = path
    names = sorted(set(sides["left"]) & set(sides["right"]))
    if not names:
        raise CalibrationError(f"--images {directory}: no image pairs (left<name>.<ext> "
                               "beside right<name>.<ext>, e.g. left01.png and right01.png)")
    return [(n, sides["left"][n], sides["right"][n]) for n in names]


def read_grey(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise CalibrationError(f"cannot read image {path}")
    return image


def shots_in(directory: str | Path) -> Iterator[Shot]:
    """The pairs of ``directory`` read as grey images, one pair at a time."""
    for name, left, right in pairs_in(directory):
        yield name, read_grey(left), read_grey(right)


def from_directory(directory: str | Path, board: Board,
                   progress: Callable[[str], None] = lambda _: None,
                   watch: Watch | None = None) -> tuple[list[View], tuple[int, int]]:
    """The views of the saved pairs in ``directory``."""
    pairs = pairs_in(directory)
    progress(f"{len(pairs)} image pairs in {directory}")
    return measure(shots_in(directory), board, watch)
