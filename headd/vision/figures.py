"""PNG figures of what the head sees, level by level (Hansen & Sommer Fig. 4, 5, 10)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from headd.pictures import ensure_directory, write_image
from headd.vision.dense import disparity_map
from headd.vision.level import level_maps
from headd.vision.pair import check_pair
from headd.vision.params import DEFAULT_PARAMS, PhaseParams
from headd.vision.pyramid import pyramid

DISPLAY_WIDTH = 512
_WHITE = (255, 255, 255)


def _gray(values: np.ndarray, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    lo = float(np.min(values)) if lo is None else lo
    hi = float(np.max(values)) if hi is None else hi
    scaled = (values.astype(np.float32) - lo) / max(hi - lo, 1e-9) * 255.0
    return np.clip(scaled, 0, 255).astype(np.uint8)


def _disparity_colours(d: np.ndarray, reliable: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Disparity in a colour map over [lo, hi]; unmeasured pixels black."""
    colour = cv2.applyColorMap(_gray(d, lo, hi), cv2.COLORMAP_JET)
    colour[~reliable] = 0
    return colour


def _display(image: np.ndarray, title: str) -> np.ndarray:
    """Scale up (nearest, so pixels stay visible) to the display width and label it."""
    scale = max(1, DISPLAY_WIDTH // image.shape[1])
    big = cv2.resize(image, (image.shape[1] * scale, image.shape[0] * scale),
                     interpolation=cv2.INTER_NEAREST)
    if big.ndim == 2:
        big = cv2.cvtColor(big, cv2.COLOR_GRAY2BGR)
    cv2.rectangle(big, (0, 0), (big.shape[1], 18), (0, 0, 0), -1)
    cv2.putText(big, title, (4, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.45, _WHITE, 1, cv2.LINE_AA)
    return big


def _scanline_plot(magnitude: np.ndarray, phase: np.ndarray, reliable: np.ndarray, row: int,
                   title: str, width: int = DISPLAY_WIDTH, height: int = 200) -> np.ndarray:
    """Magnitude (grey) and phase where reliable (green) along one row, like Fig. 4."""
    plot = np.zeros((height, width, 3), np.uint8)
    n = magnitude.shape[1]
    xs = np.linspace(0, width - 1, n).astype(np.int32)
    mag = magnitude[row] / max(float(magnitude.max()), 1e-9)
    pts = np.stack([xs, (height - 10 - mag * (height - 30)).astype(np.int32)], axis=1)
    cv2.polylines(plot, [pts], False, (160, 160, 160), 1, cv2.LINE_AA)
    ph = (phase[row] + np.pi) / (2 * np.pi)
    ys = (height - 10 - ph * (height - 30)).astype(np.int32)
    for x, y, ok in zip(xs, ys, reliable[row], strict=True):
        if ok:
            cv2.circle(plot, (int(x), int(y)), 1, (0, 220, 0), -1)
    cv2.putText(plot, title, (4, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.45, _WHITE, 1, cv2.LINE_AA)
    return plot


def write_level_figures(left: np.ndarray, right: np.ndarray, out_dir: str | Path,
                  levels: int | None = None,
                  params: PhaseParams = DEFAULT_PARAMS) -> list[Path]:
    """Write the pyramid's magnitude, phase, confidence and disparity per level, the
    scan-line of magnitude and phase, the coarse-to-fine dense map and an overview."""
    left_f, right_f, n = check_pair(left, right, levels)
    out = ensure_directory(out_dir)
    floor = params.relative_floor * float(np.mean(np.abs(left_f)))
    written: list[Path] = []
    rows_of_panels = []

    def save(name: str, image: np.ndarray) -> None:
        written.append(write_image(out / name, image))

    for level, (img_l, img_r) in enumerate(zip(pyramid(left_f, n), pyramid(right_f, n),
                                                     strict=True)):
        maps = level_maps(img_l, img_r, level, floor, params)
        limit = 3.0 * 2 ** level            # the level's measurable range, full-size pixels
        size = f"{img_l.shape[1]}x{img_l.shape[0]}"
        panels = {
            "image": _display(_gray(img_l, 0, 255), f"level {level} ({size}) left"),
            "magnitude": _display(_gray(maps.magnitude_left), "Gabor magnitude"),
            "phase": _display(_gray(maps.phase_left, -np.pi, np.pi), "phase (-pi..pi)"),
            "confidence": _display(maps.confidence.astype(np.uint8) * 255, "confidence"),
            "disparity": _display(_disparity_colours(maps.disparity, maps.confidence, -limit,
                                                     limit),
                                  f"disparity -{limit:g}..{limit:g} px (this level only)"),
        }
        for name, image in panels.items():
            save(f"level{level}_{name}.png", image)
        row = img_l.shape[0] // 2
        save(f"level{level}_scanline.png", _scanline_plot(
            maps.magnitude_left, maps.phase_left, maps.confidence, row,
            f"level {level}, row {row}: magnitude (grey), reliable phase (green)"))
        rows_of_panels.append(np.hstack([cv2.resize(p, (256, 240), interpolation=cv2.INTER_AREA)
                                         for p in panels.values()]))
    dense, confident = disparity_map(left_f, right_f, n, params=params)
    if confident.any():
        lo, hi = (float(v) for v in np.percentile(dense[confident], [1, 99]))
    else:
        lo = hi = 0.0
    if hi - lo < 1.0:
        mid = 0.5 * (lo + hi)
        lo, hi = mid - 0.5, mid + 0.5
    save("dense_disparity.png", _display(_disparity_colours(dense, confident, lo, hi),
                                         f"coarse-to-fine disparity {lo:.1f}..{hi:.1f} px "
                                         "(blue..red)"))
    save("dense_confidence.png", _display(confident.astype(np.uint8) * 255,
                                          f"measured: {confident.mean():.0%} of pixels"))
    save("overview.png", np.vstack(rows_of_panels))
    return written
