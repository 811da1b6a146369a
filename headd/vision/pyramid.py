"""The 7x7 binomial low-pass pyramid of seed 000 §3.2 (eq. 7)."""

from __future__ import annotations

import cv2
import numpy as np

# 7-tap binomial [1 6 15 20 15 6 1] / 64: the 7x7 filter is its outer product.
BINOMIAL7 = np.array([1, 6, 15, 20, 15, 6, 1], dtype=np.float32) / 64.0


def downsample(image: np.ndarray) -> np.ndarray:
    """One pyramid step: binomial blur, then keep every second row and column."""
    blurred = cv2.sepFilter2D(image, cv2.CV_32F, BINOMIAL7, BINOMIAL7,
                              borderType=cv2.BORDER_REFLECT_101)
    return blurred[::2, ::2]


def pyramid(image: np.ndarray, levels: int) -> list[np.ndarray]:
    """``levels`` images, level 0 the input (float32), each next one half the size."""
    out = [image]
    for _ in range(levels - 1):
        out.append(downsample(out[-1]))
    return out


def max_levels(shape: tuple[int, int], smallest: tuple[int, int] = (15, 16)) -> int:
    """How many levels keep the coarsest at least ``smallest`` (rows, columns):
    6 for 512x480, whose coarsest level is 16x15 as in the paper."""
    h, w = shape
    n = 1
    while -(-h // 2 ** n) >= smallest[0] and -(-w // 2 ** n) >= smallest[1]:
        n += 1
    return n
