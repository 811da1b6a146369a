"""Small figures drawn with OpenCV (no plotting library needed): curves (Hansen & Sommer
Fig. 8, Interaction Range Fig. 5, 7, 8) and the polar depth map (Hansen & Sommer Fig. 12),
written through :func:`headd.pictures.write_image`."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np

from headd.pictures import write_image

COLOURS = [(40, 40, 220), (40, 160, 40), (200, 90, 20), (160, 40, 160), (20, 150, 200)]
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_GRID = (215, 215, 215)
_INK = (30, 30, 30)


def _text(img: np.ndarray, text: str, org: tuple[int, int], scale: float = 0.45,
          colour: tuple[int, int, int] = _INK) -> None:
    cv2.putText(img, text, org, _FONT, scale, colour, 1, cv2.LINE_AA)


def _nice_step(span: float, ticks: int = 5) -> float:
    raw = span / ticks
    k = 10 ** math.floor(math.log10(raw))
    return next(m * k for m in (1, 2, 2.5, 5, 10) if m * k >= raw)


def line_plot(series: dict[str, tuple[Sequence[float], Sequence[float]]], path: str | Path, *,
              title: str, xlabel: str, ylabel: str, size: tuple[int, int] = (760, 460),
              ylim: tuple[float, float] | None = None) -> Path:
    w, h = size
    left, right, top, bottom = 70, 20, 40, 50
    img = np.full((h, w, 3), 255, np.uint8)
    xs_all = [x for xs, _ in series.values() for x in xs]
    ys_all = [y for _, ys in series.values() for y in ys if y is not None and math.isfinite(y)]
    # A method that estimated nothing (too few samples to train a fusion on) is a curve
    # with no points: its axes are drawn all the same.
    x0, x1 = (min(xs_all), max(xs_all)) if xs_all else (0.0, 1.0)
    if ylim:
        y0, y1 = ylim
    else:
        y0, y1 = (min(0.0, min(ys_all)), max(ys_all) * 1.05) if ys_all else (0.0, 1.0)
    x1 = x1 if x1 > x0 else x0 + 1
    y1 = y1 if y1 > y0 else y0 + 1

    def px(x: float, y: float) -> tuple[int, int]:
        return (int(left + (x - x0) / (x1 - x0) * (w - left - right)),
                int(h - bottom - (min(max(y, y0), y1) - y0) / (y1 - y0) * (h - top - bottom)))

    for yv in np.arange(math.ceil(y0 / (ys := _nice_step(y1 - y0))) * ys, y1 + 1e-9, ys):
        cv2.line(img, px(x0, yv), px(x1, yv), _GRID, 1)
        _text(img, f"{yv:g}", (8, px(x0, yv)[1] + 4), 0.4)
    for xv in np.arange(math.ceil(x0 / (xs := _nice_step(x1 - x0))) * xs, x1 + 1e-9, xs):
        cv2.line(img, px(xv, y0), px(xv, y1), _GRID, 1)
        _text(img, f"{xv:g}", (px(xv, y0)[0] - 8, h - bottom + 18), 0.4)
    cv2.rectangle(img, px(x0, y1), px(x1, y0), _INK, 1)
    for k, (label, (xs, ys)) in enumerate(series.items()):
        colour = COLOURS[k % len(COLOURS)]
        pts = [px(x, y) for x, y in zip(xs, ys, strict=True) if y is not None and math.isfinite(y)]
        if len(pts) > 1:
            cv2.polylines(img, [np.array(pts, np.int32)], False, colour, 2, cv2.LINE_AA)
        for p in pts:
            cv2.circle(img, p, 2, colour, -1, cv2.LINE_AA)
        cv2.line(img, (w - 250, top + 12 + 18 * k), (w - 225, top + 12 + 18 * k), colour, 2)
        _text(img, label, (w - 218, top + 16 + 18 * k), 0.42)
    _text(img, title, (left, 24), 0.55)
    _text(img, xlabel, (w // 2 - 40, h - 12), 0.45)
    _text(img, ylabel, (8, top - 10), 0.45)
    return write_image(path, img)


SURFACE_JUMP = 0.15     # a depth step over this fraction of the nearer depth: another surface


def polar_depth_plot(measured: Sequence[tuple[float, float]], path: str | Path, *,
                     truth: Sequence[tuple[float, float]] = (), title: str = "",
                     size: int = 620) -> Path:
    """Depth Z(gamma) as the radius, gaze azimuth as the angle (forward is up, right is
    right), as in Hansen & Sommer Fig. 12. Pairs are (azimuth_deg, z_mm). The measured
    points are dots joined in azimuth order where they lie on one surface (a step in depth
    of more than SURFACE_JUMP is left open); the true depths are rings drawn over them, so
    that both show where they agree."""
    w, h = size, int(size * 0.62)
    img = np.full((h, w, 3), 255, np.uint8)
    cx, cy = w // 2, h - 30
    zmax = max([z for _, z in list(measured) + list(truth)] + [1000.0]) / 1000.0
    rings = int(math.ceil(zmax))
    # Room for the azimuth labels beyond the outer ring, +-90 deg included.
    scale = (min(cx - 40, cy - 20)) / (rings + 0.25)
    px = _polar_pixel(cx, cy, scale)
    for r in range(1, rings + 1):
        cv2.ellipse(img, (cx, cy), (int(r * scale), int(r * scale)), 0, 180, 360, _GRID, 1,
                    cv2.LINE_AA)
        _text(img, f"{r} m", (cx + 3, cy - int(r * scale) + 14), 0.38, (120, 120, 120))
    for az in range(-90, 91, 30):
        cv2.line(img, (cx, cy), px(az, rings), _GRID, 1, cv2.LINE_AA)
        _text(img, f"{az:+d}" if az else "0", _label_origin(px(az, rings + 0.12), az), 0.38,
              (120, 120, 120))
    measured_pts = [(px(a, z / 1000.0), z) for a, z in sorted(measured)]
    for (p, z), (q, z_next) in itertools.pairwise(measured_pts):
        if abs(z_next - z) <= SURFACE_JUMP * min(z, z_next):
            cv2.line(img, p, q, COLOURS[0], 2, cv2.LINE_AA)
    for p, _ in measured_pts:
        cv2.circle(img, p, 3, COLOURS[0], -1, cv2.LINE_AA)
    truth_colour = (60, 60, 60)
    for a, z in truth:
        cv2.circle(img, px(a, z / 1000.0), 6, truth_colour, 1, cv2.LINE_AA)
    for k, (label, data, colour) in enumerate((("measured Z", measured, COLOURS[0]),
                                              ("true Z", truth, truth_colour))):
        if data:
            y = 40 + 18 * k
            if k == 0:
                cv2.line(img, (14, y), (38, y), colour, 2)
            else:
                cv2.circle(img, (26, y), 6, colour, 1, cv2.LINE_AA)
            _text(img, label, (44, y + 4), 0.42)
    _text(img, title, (14, 20), 0.5)
    return write_image(path, img)


def _polar_pixel(cx: int, cy: int, scale: float) -> Callable[[float, float], tuple[int, int]]:
    """(azimuth deg, z m) -> the pixel: forward up, right right."""
    def px(az: float, z_m: float) -> tuple[int, int]:
        a = math.radians(az)
        return round(cx + z_m * scale * math.sin(a)), round(cy - z_m * scale * math.cos(a))
    return px


def _label_origin(at: tuple[int, int], az: int) -> tuple[int, int]:
    """Where an azimuth label's text starts so that it sits beside ``at``, outward: to the
    left of it on the left, to the right on the right, centred above straight ahead."""
    x, y = at
    width = 26                                   # "+90" at scale 0.38
    if az < 0:
        return x - width, y + 4
    if az > 0:
        return x + 2, y + 4
    return x - 4, y - 4
