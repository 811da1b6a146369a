"""Middlebury's 2014 and 2021 stereo scenes (https://vision.middlebury.edu/stereo/data/)
as real pairs with ground truth for ``headd bench vision --real``.

A scene is a directory holding ``im0.png`` and ``im1.png`` (the rectified left and right
images), ``disp0.pfm`` (``disp0GT.pfm`` in MiddEval3: the left image's disparity
x_left - x_right in pixels, float, inf where unknown; PFM stores its rows bottom to top)
and ``calib.txt`` (``width``, ``height``, ``ndisp``, ``doffs``, ...). ``doffs``, the
principal points' offset, enters only the depth, Z = baseline f / (d + doffs): the pixel
disparity is ``disp0`` itself, so it is not added. The full-size scenes are about
3000 px wide; :func:`downscale` makes them smaller the way a smaller camera would see
them. Any fault of a scene's files is a one-line :class:`ConfigError` naming the file.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from headd.config import ConfigError

LEFT, RIGHT, CALIB = "im0.png", "im1.png", "calib.txt"
DISPARITIES = ("disp0.pfm", "disp0GT.pfm")        # 2014/2021's name, then MiddEval3's
CALIB_NUMBERS = ("width", "height", "ndisp")      # what the bench checks calib.txt for
LAYOUT = f"{LEFT}, {RIGHT}, {DISPARITIES[0]} (or {DISPARITIES[1]}) and {CALIB}"


@dataclass(frozen=True)
class Scene:
    """One scene read: grey images, the truth (px, 0 where unknown) and calib.txt's
    entries as written."""

    name: str
    left: np.ndarray
    right: np.ndarray
    truth: np.ndarray
    calib: dict[str, str]


def find_scenes(directory: Path) -> list[Path]:
    """``directory`` itself if it is a scene (it holds ``im0.png``), and each of its
    subdirectories that is, sorted."""
    if not directory.is_dir():
        return []
    candidates = [directory, *sorted(p for p in directory.iterdir() if p.is_dir())]
    return [d for d in candidates if (d / LEFT).is_file()]


def read_scene(directory: Path) -> Scene:
    """The scene in ``directory``, checked: every file there and readable, one size
    (calib.txt's width and height too), some disparity known."""
    left, right = _grey(directory / LEFT), _grey(directory / RIGHT)
    found = [directory / n for n in DISPARITIES if (directory / n).is_file()]
    disparity = read_pfm(found[0] if found else directory / DISPARITIES[0])
    calib = read_calib(directory / CALIB)
    h, w = left.shape
    for path, shape in ((directory / RIGHT, right.shape), (found[0], disparity.shape)):
        if shape != left.shape:
            raise ConfigError(f"{path}: {shape[1]}x{shape[0]}, but {LEFT} is {w}x{h}")
    if (float(calib["width"]), float(calib["height"])) != (w, h):
        raise ConfigError(f"{directory / CALIB}: width={calib['width']} "
                          f"height={calib['height']}, but {LEFT} is {w}x{h}")
    known = np.isfinite(disparity) & (disparity > 0)
    if not known.any():
        raise ConfigError(f"{found[0]}: no known disparity (every value inf, NaN or <= 0)")
    truth = np.where(known, disparity, 0).astype(np.float32)
    return Scene(directory.resolve().name, left, right, truth, calib)


def read_pfm(path: Path) -> np.ndarray:
    """A one-channel PFM (``Pf``) as float32, its rows top to bottom: three header lines
    ('Pf', width height, the scale: negative little-endian, positive big-endian, its
    magnitude ignored, as Middlebury reads it), then the rows bottom to top. OpenCV
    reads PFM too, but divides by the scale's magnitude and logs its own lines."""
    _exists(path)
    try:
        with path.open("rb") as f:
            magic, size, scale = (f.readline().strip() for _ in range(3))
            data = f.read()
        w, h = (int(v) for v in size.split())
        sign = float(scale)
    except (OSError, ValueError):
        raise ConfigError(f"{path}: not a readable PFM (its header is not 'Pf', width "
                          "height, scale on three lines)") from None
    if magic != b"Pf":
        raise ConfigError(f"{path}: not a one-channel PFM (it starts {magic[:8]!r}, "
                          "not 'Pf')")
    if w < 1 or h < 1 or not np.isfinite(sign) or sign == 0 or len(data) != 4 * w * h:
        raise ConfigError(f"{path}: not a readable PFM ({len(data)} bytes after its "
                          f"header, scale {sign:g}: {w}x{h} float32 are {4 * w * h} bytes)")
    rows = np.frombuffer(data, "<f4" if sign < 0 else ">f4").reshape(h, w)
    return np.flipud(rows).astype(np.float32)


def read_calib(path: Path) -> dict[str, str]:
    """calib.txt's ``key=value`` lines, checked for the numbers :data:`CALIB_NUMBERS`."""
    _exists(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path}: not readable ({err})") from None
    calib = dict(line.split("=", 1) for line in text.splitlines() if "=" in line)
    calib = {k.strip(): v.strip() for k, v in calib.items()}
    for key in CALIB_NUMBERS:
        try:
            float(calib[key])
        except (KeyError, ValueError):
            raise ConfigError(f"{path}: no {key}=<number> in it") from None
    return calib


def downscale(left: np.ndarray, right: np.ndarray, truth: np.ndarray,
              factor: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pair at ``factor`` (0 < factor <= 1) of its size: the images averaged over each
    new pixel's footprint (``cv2.INTER_AREA``, as a smaller sensor sees them), the truth
    averaged over the same footprint and scaled with the columns, unknown (0) wherever
    any pixel of its footprint is unknown."""
    if factor == 1.0:
        return left, right, truth
    h, w = truth.shape
    size = (max(1, round(w * factor)), max(1, round(h * factor)))
    area = {"dsize": size, "interpolation": cv2.INTER_AREA}
    known = (truth > 0).astype(np.float32)
    share = cv2.resize(known, **area)
    mean = cv2.resize(truth * known, **area) / np.maximum(share, 1e-6)
    scaled = np.where(share > 1.0 - 1e-4, mean * np.float32(size[0] / w), 0.0)
    return (cv2.resize(left, **area), cv2.resize(right, **area),
            scaled.astype(np.float32))


def _grey(path: Path) -> np.ndarray:
    _exists(path)
    with _opencv_quiet():
        image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise ConfigError(f"{path}: not a readable image")
    return image


def _exists(path: Path) -> None:
    if not path.is_file():
        raise ConfigError(f"{path}: missing (a Middlebury scene is {LAYOUT})")


@contextmanager
def _opencv_quiet() -> Iterator[None]:
    """OpenCV's own log lines off while it reads: a bad file is this module's one line."""
    before = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    try:
        yield
    finally:
        cv2.utils.logging.setLogLevel(before)
