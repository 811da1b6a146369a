"""Stereo pairs with known disparity, for tests and benchmarks.

A pair is what two parallel cameras see of a fronto-parallel textured plane:
the right image is the left one moved by ``disparity`` pixels (x_right =
x_left - d), shifted exactly (in the Fourier domain, so sub-pixel shifts are
band-limited and true) from a texture wider than the images, so that the strip
one camera sees and the other does not is real, as with cameras.
"""

from __future__ import annotations

import cv2
import numpy as np


def random_texture(shape: tuple[int, int], *, blur_px: float = 1.5, seed: int = 0,
                   low: float = 20.0, high: float = 220.0) -> np.ndarray:
    """Blurred uniform noise scaled to [low, high], float32."""
    rng = np.random.default_rng(seed)
    noise = rng.random(shape).astype(np.float32)
    texture = cv2.GaussianBlur(noise, (0, 0), blur_px) if blur_px > 0 else noise
    lo, hi = float(texture.min()), float(texture.max())
    return (texture - lo) / max(hi - lo, 1e-9) * (high - low) + low


def shifted_pair(disparity: float, shape: tuple[int, int] = (480, 512), *,
                 blur_px: float = 1.5, seed: int = 0,
                 margin: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """(left, right) float32 images with right(x) = left(x + disparity) everywhere."""
    if abs(disparity) > margin:
        raise ValueError(f"|disparity| {abs(disparity)} exceeds the margin {margin}")
    rows, cols = shape
    texture = random_texture((rows, cols + 2 * margin), blur_px=blur_px, seed=seed)
    spectrum = np.fft.rfft(texture, axis=1)
    k = 2 * np.pi * np.fft.rfftfreq(texture.shape[1])
    moved = np.fft.irfft(spectrum * np.exp(1j * k * disparity)[None, :], n=texture.shape[1],
                         axis=1).astype(np.float32)
    return (np.ascontiguousarray(texture[:, margin:margin + cols]),
            np.ascontiguousarray(moved[:, margin:margin + cols]))


def to_uint8(image: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)
