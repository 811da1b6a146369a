"""A stereo pair as the measurements take it: checked, with a clear error for a bad one."""

from __future__ import annotations

import numpy as np

from headd.vision.gabor import DEFAULT_FILTER
from headd.vision.pyramid import max_levels


def _as_image(name: str, image: object, keep_uint8: bool = False) -> np.ndarray:
    if not isinstance(image, np.ndarray):
        raise ValueError(f"{name} image must be a numpy array, not {type(image).__name__}")
    if image.ndim != 2:
        raise ValueError(f"{name} image must be 2-D grayscale, got shape {image.shape}")
    if image.dtype != np.uint8 and not np.issubdtype(image.dtype, np.floating):
        raise ValueError(f"{name} image has dtype {image.dtype}; use uint8 or a float type")
    if image.dtype != np.uint8 and not np.isfinite(image).all():
        raise ValueError(f"{name} image contains NaN or infinite values")
    if keep_uint8 and image.dtype == np.uint8:
        return image
    return image.astype(np.float32, copy=False)


def check_pair(left: object, right: object, levels: int | None, *,
               keep_uint8: bool = False) -> tuple[np.ndarray, np.ndarray, int]:
    """Validate a stereo pair and the levels asked for; float32 images (uint8 ones kept
    as they are with ``keep_uint8``) and the level count."""
    left_f = _as_image("left", left, keep_uint8)
    right_f = _as_image("right", right, keep_uint8)
    if left_f.shape != right_f.shape:
        raise ValueError(f"left and right images differ in shape: {left_f.shape} vs "
                         f"{right_f.shape}")
    size = DEFAULT_FILTER.size
    if levels is None:
        levels = max_levels(left_f.shape)
    if isinstance(levels, bool) or not isinstance(levels, (int, np.integer)) or levels < 1:
        raise ValueError(f"levels must be a positive integer, not {levels!r}")
    h, w = left_f.shape
    ch, cw = -(-h // 2 ** (levels - 1)), -(-w // 2 ** (levels - 1))
    if ch < size or cw < size:
        raise ValueError(f"a {w}x{h} image is too small for {levels} levels: the coarsest "
                         f"would be {cw}x{ch}, smaller than the {size}x{size} filter")
    return left_f, right_f, int(levels)
