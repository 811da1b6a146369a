"""Real photographs as the scenes' textures (``[sim] textures = "photos"``).

The photographs are those of Debian's ``opencv-doc`` package, read from where it installs
them; nothing is downloaded. Only single photographs of real things are used: not the
Aloe stereo pair nor the stereo calibration images (the vision bench scores those, and
scoring data stays out of the simulator), nor drawings, renders, logos or paintings.

A texture is cut into blocks of :data:`PHOTO_BLOCK_TEXELS`, each a crop of one photograph
drawn from the scene's seed, taken at one photo pixel a texel where the photo is big
enough (so its edges, flat regions and repeated patterns keep their size) and converted to
grey; the surface keeps its physical size.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

from headd.drivers.errors import NotAvailableError

if TYPE_CHECKING:    # imported where a texture is made: the directory is named without it
    import numpy as np

PHOTO_DIRECTORY = Path("/usr/share/doc/opencv-doc/examples/data")
PHOTOS = ("aero1.jpg", "apple.jpg", "baboon.jpg", "basketball1.png", "board.jpg",
          "box_in_scene.png", "building.jpg", "butterfly.jpg", "fruits.jpg", "graf1.png",
          "home.jpg", "leuvenA.jpg", "messi5.jpg", "orange.jpg", "pca_test1.jpg",
          "rubberwhale1.png", "smarties.png", "squirrel_cls.jpg", "stuff.jpg", "sudoku.png")
# About the photographs' own size: at the scenes' 4 mm texel a block is 1.5 m, and a
# photo pixel is a texel, neither blurred by enlarging nor aliased by shrinking.
PHOTO_BLOCK_TEXELS = 384


class PhotosMissing(NotAvailableError):
    """The photographs are not installed."""


def require_photos(directory: Path | None = None) -> None:
    """Raise :class:`PhotosMissing` (one line naming the package) unless every
    photograph is in ``directory`` (default :data:`PHOTO_DIRECTORY`)."""
    directory = directory or PHOTO_DIRECTORY
    missing = [name for name in PHOTOS if not (directory / name).is_file()]
    if missing:
        raise PhotosMissing(f"textures \"photos\" need opencv-doc's photographs, and "
                            f"{directory / missing[0]} is not there: apt install opencv-doc")


@lru_cache(maxsize=len(PHOTOS))
def grey_photo(name: str) -> np.ndarray:
    """One photograph, in grey (OpenCV's luma weights)."""
    require_photos()
    import cv2  # here: the photographs' directory is named without loading OpenCV

    image = cv2.imread(str(PHOTO_DIRECTORY / name), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise PhotosMissing(f"{PHOTO_DIRECTORY / name} is not a readable image: "
                            "apt install --reinstall opencv-doc")
    return image


def photo_crop(rows: int, cols: int, rng: np.random.Generator) -> np.ndarray:
    """A ``rows`` x ``cols`` crop of a photograph drawn by ``rng``, at one photo pixel a
    texel if it fits, else the largest crop of that shape, resized."""
    photo = grey_photo(PHOTOS[int(rng.integers(len(PHOTOS)))])
    height, width = photo.shape
    fit = min(1.0, height / rows, width / cols)
    crop_rows, crop_cols = max(1, int(rows * fit)), max(1, int(cols * fit))
    y0 = int(rng.integers(0, height - crop_rows + 1))
    x0 = int(rng.integers(0, width - crop_cols + 1))
    crop = photo[y0:y0 + crop_rows, x0:x0 + crop_cols]
    if crop.shape != (rows, cols):
        import cv2

        crop = cv2.resize(crop, (cols, rows), interpolation=cv2.INTER_CUBIC)
    return crop


def photo_texture(rows: int, cols: int, rng: np.random.Generator) -> np.ndarray:
    """A texture of ``rows`` x ``cols`` texels made of photo crops, block by block."""
    import numpy as np

    out = np.empty((rows, cols), np.uint8)
    for r0 in range(0, rows, PHOTO_BLOCK_TEXELS):
        for c0 in range(0, cols, PHOTO_BLOCK_TEXELS):
            r1, c1 = min(rows, r0 + PHOTO_BLOCK_TEXELS), min(cols, c0 + PHOTO_BLOCK_TEXELS)
            out[r0:r1, c0:c1] = photo_crop(r1 - r0, c1 - c0, rng)
    return out
