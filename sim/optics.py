"""A unit's cameras as light meets the sensor: OpenCV's lens distortion (k1, k2, p1, p2,
k3), the remap that draws a pinhole image through it, and the photometry and noise of
each camera (:class:`headd.sim.unit.CameraTruth`).

The renderer draws an undistorted pinhole image on a canvas a little larger than the
sensor (barrel distortion brings more of the world into the corners); one
``cv2.remap`` per image then bends it. The remap is computed once per camera and
sampling (below), by
inverting the distortion pixel by pixel (fixed-point iteration, as OpenCV's
``undistortPoints`` does, to 1e-9 of the normalised coordinates).

A scene says how finely its images are integrated over each sensor pixel
(``Scene.pixel_samples``). With one sample the pinhole canvas is drawn at the sensor's
scale and the lens's remap reads it once per pixel, bilinearly: fast enough for 25 fps
(the lab scene, a pair: 23 ms). With n samples the canvas is drawn n times finer and the
remap reads it at n x n points of each pixel, which are averaged, as a sensor integrates
the light over its pixel (a pair: 58 ms at n = 2, 121 ms at n = 4). A calibration board
needs that: its corners must land where its geometry puts them to a few thousandths of
a pixel, and two bilinear resamplings of a blurred edge (the canvas's, then the lens's)
move them by 0.01-0.02 px, differently across the image. Measured on unit 1's cameras
against the corners' true projections: the views' mean offsets 0.016 px RMS with one
sample, 0.006 px with 4 x 4 (the detector's noise alone: 0.005 px), and the corner RMS
0.037-0.045 against 0.028-0.034 px. Small as they are, those offsets moved the
calibrated principal points by 0.3-0.5 px.

A board fills only part of an image (a third of one camera's in the camera calibration's
single views, less of the other's), and the rest is the background. So through a float
(n > 1) lens map a camera draws only the window of the canvas that the sensor pixels
reaching the board read, and remaps only those pixels (:meth:`LensMap.part`, from the
canvas box each 8 x 8 block of pixels reads): the same pixels as the whole canvas, bit
for bit, in a third to two thirds of the time (unit 1's 224 calibration views: 24 ms a
pair against 38 ms, with the lens maps made).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import cv2
import numpy as np

from headd.drivers.kinematics import CameraPose, project
from headd.drivers.model import HeadModel
from headd.sim.render import Renderer
from headd.sim.scene import Scene
from headd.sim.true_kinematics import true_camera_poses
from headd.sim.unit import CameraTruth, Photometry, UnitTruth

_ITERATIONS = 60
_TOLERANCE = 1e-9
_TILE = 128                      # a side of the squares undistorted at a time (fit a cache)
_MARGIN_PX = 3                   # canvas beyond the farthest pixel the remap reads
_READ_BLOCK_PX = 8               # sensor pixels a side of the blocks whose canvas reads are kept


def distort(x: np.ndarray, y: np.ndarray,
            dist: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Normalised undistorted coordinates to distorted ones (OpenCV's model)."""
    k1, k2, p1, p2, k3 = dist
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return xd, yd


def undistort(xd: np.ndarray, yd: np.ndarray,
              dist: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The inverse of :func:`distort`, by fixed-point iteration, in tiles of
    :data:`_TILE` points (2-D arrays: squares of the image; others: runs of the flattened
    array): each tile's arrays stay in the cache, and it stops when its own points have
    converged, those near the centre after two or three steps, the corners' after a dozen
    (a 4 x 4 lens map's 4.9 million points: 0.8 s of CPU against 2.8 s iterated whole on a
    busy machine, 1.1 s in runs of the rows; the same to 1e-7 px)."""
    shape = np.broadcast(xd, yd).shape
    xd, yd = (np.broadcast_to(a, shape) for a in (xd, yd))
    if len(shape) != 2:
        xd, yd = (a.reshape(1, -1) for a in (xd, yd))
    x, y = np.empty(xd.shape), np.empty(yd.shape)
    side = _TILE if len(shape) == 2 else _TILE * _TILE
    rows, cols = xd.shape
    for i in range(0, rows, _TILE if len(shape) == 2 else 1):
        for j in range(0, cols, side):
            tile = (slice(i, i + (_TILE if len(shape) == 2 else 1)), slice(j, j + side))
            x[tile], y[tile] = _undistort_block(xd[tile], yd[tile], dist)
    return x.reshape(shape), y.reshape(shape)


def _undistort_block(xd: np.ndarray, yd: np.ndarray,
                     dist: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    k1, k2, p1, p2, k3 = dist
    x, y = xd.copy(), yd.copy()
    if x.size == 0:
        return x, y
    for _ in range(_ITERATIONS):
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        nx, ny = (xd - dx) / radial, (yd - dy) / radial
        step = max(float(np.abs(nx - x).max()), float(np.abs(ny - y).max()))
        x, y = nx, ny
        if step < _TOLERANCE:
            break
    return x, y


@dataclass(frozen=True)
class LensMap:
    """Where each sensor pixel looks on the pinhole canvas: the canvas's size and
    principal point (in its own pixels, ``samples`` to a sensor pixel), and the remap's
    maps (fixed point, for speed, at one sample; else float, n x n points a pixel).
    With float maps, ``reads``: per block of :data:`_READ_BLOCK_PX` sensor pixels a side,
    the box of canvas positions its samples read (lo_u, lo_v, hi_u, hi_v), so that a
    board that covers part of the image is drawn and remapped there alone
    (:meth:`part`)."""

    canvas_size: tuple[int, int]                  # (width, height)
    canvas_cx: float
    canvas_cy: float
    map1: np.ndarray
    map2: np.ndarray
    samples: int = 1
    sensor_size: tuple[int, int] = (0, 0)         # (width, height)
    reads: np.ndarray | None = None               # (rows, columns, 4) of blocks

    def part(self, extent: tuple[int, int, int, int],
             reach: int = 0) -> tuple[tuple[int, int, int, int], tuple[int, int, int, int]] | None:
        """The sensor box (x0, y0, x1, y1) of the pixels whose samples read any canvas
        pixel of ``extent`` (x0, y0, x1, y1), grown by ``reach`` canvas pixels (a
        motion blur's), and the canvas window its samples read, also grown by ``reach``
        (a blurred pixel there is made of canvas pixels within the window); None when
        no sensor pixel reads ``extent``. Needs :attr:`reads`."""
        assert self.reads is not None, "a part of the image needs a float lens map"
        x0, y0, x1, y1 = (extent[0] - reach, extent[1] - reach, extent[2] + reach,
                          extent[3] + reach)
        lo_u, lo_v, hi_u, hi_v = np.moveaxis(self.reads, -1, 0)
        # A sample at m reads canvas pixels floor(m) and floor(m) + 1.
        hit = (hi_u >= x0 - 1) & (lo_u < x1) & (hi_v >= y0 - 1) & (lo_v < y1)
        rows, cols = np.nonzero(hit.any(axis=1))[0], np.nonzero(hit.any(axis=0))[0]
        if not len(rows):
            return None
        b, (w, h), (cw, ch) = _READ_BLOCK_PX, self.sensor_size, self.canvas_size
        blocks = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
        box = (int(cols[0]) * b, int(rows[0]) * b, min(w, (int(cols[-1]) + 1) * b),
               min(h, (int(rows[-1]) + 1) * b))
        # A pixel more each side than bilinear reads: the remap rounds a sample's
        # position to 1/32 px first, and may read the next pixel (with no weight).
        window = (max(0, int(np.floor(lo_u[blocks].min())) - 1 - reach),
                  max(0, int(np.floor(lo_v[blocks].min())) - 1 - reach),
                  min(cw, int(np.floor(hi_u[blocks].max())) + 3 + reach),
                  min(ch, int(np.floor(hi_v[blocks].max())) + 3 + reach))
        return box, window

    def apply(self, canvas: np.ndarray,
              box: tuple[int, int, int, int] | None = None) -> np.ndarray:
        """The sensor's image of ``canvas``; with ``box`` (x0, y0, x1, y1), of that part of
        the sensor alone, pixel for pixel as the whole image's (it reads only the canvas
        window :meth:`part` gives with the box)."""
        map1, map2, size = self.map1, self.map2, self.sensor_size
        if box is not None:
            c0, r0, c1, r1 = box
            n = self.samples
            map1 = map1[r0 * n:r1 * n, c0 * n:c1 * n]
            map2 = map2[r0 * n:r1 * n, c0 * n:c1 * n]
            size = (c1 - c0, r1 - r0)
        image = cv2.remap(canvas, map1, map2, cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE)
        if self.samples == 1:
            return image
        # An integer factor: INTER_AREA averages each pixel's n x n points.
        return cv2.resize(image, size, interpolation=cv2.INTER_AREA)


def _block_reads(map_u: np.ndarray, map_v: np.ndarray, step: int) -> np.ndarray:
    """Per block of ``step`` x ``step`` entries of the maps, the extremes of the canvas
    positions they read: (rows, columns, 4) as lo_u, lo_v, hi_u, hi_v."""
    pad = ((0, -map_u.shape[0] % step), (0, -map_u.shape[1] % step))
    extremes = []
    for reduce in (np.min, np.max):
        for m in (map_u, map_v):
            if pad != ((0, 0), (0, 0)):
                m = np.pad(m, pad, mode="edge")       # repeats of samples read anyway
            blocks = m.reshape(m.shape[0] // step, step, m.shape[1] // step, step)
            extremes.append(reduce(blocks, axis=(1, 3)))
    return np.stack(extremes, axis=-1)


@lru_cache(maxsize=4)           # a unit's two cameras at two samplings; 4 x 4: 31 MB each
def lens_map(camera: CameraTruth, width: int, height: int, samples: int = 1) -> LensMap:
    """The remap of ``camera``'s distortion over a ``width`` x ``height`` sensor, read at
    ``samples`` x ``samples`` points of each pixel (the module's docstring says why).
    Made once per camera and sampling in a process (its inversion takes 20-40 ms, and
    every head of an experiment's task is of the same unit)."""
    offsets = (np.arange(samples) + 0.5) / samples - 0.5     # within a pixel, from its centre
    us = (np.arange(width)[:, None] + offsets).ravel()
    vs = (np.arange(height)[:, None] + offsets).ravel()
    u, v = np.meshgrid(us, vs)
    x, y = undistort((u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, camera.dist)
    pu, pv = camera.fx * x, camera.fy * y        # canvas pixels from the principal point
    lo_u = int(np.floor(pu.min())) - _MARGIN_PX
    lo_v = int(np.floor(pv.min())) - _MARGIN_PX
    hi_u = int(np.ceil(pu.max())) + _MARGIN_PX
    hi_v = int(np.ceil(pv.max())) + _MARGIN_PX
    ccx, ccy = float(-lo_u), float(-lo_v)
    size = (hi_u - lo_u + 1, hi_v - lo_v + 1)
    if samples == 1:
        map1, map2 = cv2.convertMaps((pu + ccx).astype(np.float32),
                                     (pv + ccy).astype(np.float32), cv2.CV_16SC2)
        return LensMap(size, ccx, ccy, map1, map2, 1, (width, height))
    # On a canvas n times finer, pixel centres at integers: x_fine = n (x + 0.5) - 0.5.
    def fine(c: float) -> float:
        return samples * (c + 0.5) - 0.5
    map_u = (samples * (pu + ccx + 0.5) - 0.5).astype(np.float32)
    map_v = (samples * (pv + ccy + 0.5) - 0.5).astype(np.float32)
    return LensMap((size[0] * samples, size[1] * samples), fine(ccx), fine(ccy),
                   map_u, map_v, samples, (width, height),
                   _block_reads(map_u, map_v, _READ_BLOCK_PX * samples))


class Sensor:
    """One camera's photometry and noise, applied to a rendered 8-bit image:
    ``grey = offset + 255 (gain v(r) I / 255) ** gamma + noise``, with the vignetting
    v(r) = 1 - vignetting (r / r_corner)^2 from the principal point."""

    def __init__(self, camera: CameraTruth, width: int, height: int, seed: int) -> None:
        p: Photometry = camera.photometry
        u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
        r2 = (u - camera.cx) ** 2 + (v - camera.cy) ** 2
        vig = 1.0 - p.vignetting * r2 / r2.max()
        # (gain v I / 255) ** gamma = (gain v) ** gamma (I / 255) ** gamma: one factor per
        # pixel and one lookup table per grey level.
        self.factor = (255.0 * (p.gain * vig) ** p.gamma).astype(np.float32)
        # The factor per channel too, so that OpenCV multiplies a colour image in one pass.
        self._factor_bgr = cv2.merge([self.factor] * 3)
        self.lut = ((np.arange(256) / 255.0) ** p.gamma).astype(np.float32)
        self.offset = np.float32(p.offset_grey)
        self.sigma = camera.noise_sigma
        self._rng = np.random.default_rng(seed)

    def apply(self, image: np.ndarray, noise: bool = True) -> np.ndarray:
        return self.expose(self.photometry(image), noise)

    def photometry(self, image: np.ndarray) -> np.ndarray:
        """The light of ``image`` as this sensor responds to it, before its offset and
        noise (float32): what a camera that has not moved gives every frame alike."""
        out = cv2.LUT(image, self.lut)
        cv2.multiply(out, self.factor if out.ndim == 2 else self._factor_bgr, dst=out)
        return out

    def expose(self, photometric: np.ndarray, noise: bool = True) -> np.ndarray:
        """The 8-bit frame of a :meth:`photometry` (left as it was): the offset, a new
        draw of the noise, rounding and saturation."""
        # Seen as one channel, a colour image's every sample gets the offset and its noise
        # (OpenCV's scalar would reach the first channel only).
        flat = photometric.reshape(photometric.shape[0], -1)
        if noise and self.sigma > 0:
            # OpenCV's generator is five times numpy's speed; seeded from this sensor's
            # own, each frame, so that a camera's noise does not depend on the other's.
            cv2.setRNGSeed(int(self._rng.integers(1 << 31)))
            grain = np.empty(flat.shape, np.float32)
            cv2.randn(grain, float(self.offset), self.sigma)
        else:
            grain = float(self.offset)
        # The sum rounded and saturated to 0..255 as it is stored (one pass).
        return cv2.add(flat, grain, dtype=cv2.CV_8U).reshape(photometric.shape)


def _blur_size(shift_px: tuple[float, float]) -> int:
    """The side of :func:`motion_blur`'s kernel for ``shift_px`` (0: no blur)."""
    length = float(np.hypot(*shift_px))
    return 0 if length < 0.5 else int(np.ceil(length)) | 1   # odd, centred on the middle


def blur_reach(shift_px: tuple[float, float] | None) -> int:
    """How far (px) :func:`motion_blur` along ``shift_px`` spreads a pixel."""
    return 0 if shift_px is None else _blur_size(shift_px) // 2 + 1


def motion_blur(image: np.ndarray, shift_px: tuple[float, float]) -> np.ndarray:
    """``image`` averaged along a straight image motion of ``shift_px`` (du, dv): what the
    sensor integrates over an exposure while the camera turns."""
    du, dv = shift_px
    length = float(np.hypot(du, dv))
    size = _blur_size(shift_px)
    if size == 0:
        return image
    kernel = np.zeros((size, size), np.float32)
    c = size // 2
    steps = max(2, int(np.ceil(length)) * 2)
    for t in np.linspace(-0.5, 0.5, steps):
        x, y = c + t * du, c + t * dv
        x0, y0 = int(np.floor(x)), int(np.floor(y))
        fx, fy = x - x0, y - y0
        for xx, yy, w in ((x0, y0, (1 - fx) * (1 - fy)), (x0 + 1, y0, fx * (1 - fy)),
                          (x0, y0 + 1, (1 - fx) * fy), (x0 + 1, y0 + 1, fx * fy)):
            if 0 <= xx < size and 0 <= yy < size:
                kernel[yy, xx] += w
    kernel /= kernel.sum()
    # Only the rows and columns the motion crossed: a vergence turn's is one or two rows
    # of a square (a 20 px blur of a canvas: 2 ms instead of 7), the same sums.
    rows, cols = np.nonzero(kernel.any(axis=1))[0], np.nonzero(kernel.any(axis=0))[0]
    y0, y1, x0, x1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    return cv2.filter2D(image, -1, kernel[y0:y1, x0:x1], anchor=(int(c - x0), int(c - y0)),
                        borderType=cv2.BORDER_REPLICATE)


@dataclass(frozen=True, eq=False)      # compared by identity (UnitOptics.draw's cache)
class Imaging:
    """How one camera forms its images of a scene: the pinhole renderer (at the
    sensor, or on the lens's canvas) and the lens's remap to the sensor (None: drawn at
    the sensor directly)."""

    renderer: Renderer
    lens: LensMap | None


class UnitOptics:
    """Both cameras of a unit, from the scene to the sensor's grey levels: the pinhole
    renderer at each camera's true intrinsics (on the lens's canvas), the pose through
    the unit's true kinematics, motion blur, the lens's remap, photometry and noise.
    Unit 0 at one sample a pixel draws exactly the ideal pinhole pair (a board, at 4 x 4,
    through the same finer canvas as a unit's)."""

    def __init__(self, model: HeadModel, unit: UnitTruth, seed: int = 0) -> None:
        self.model = model
        self.unit = unit
        w, h = model.camera.width, model.camera.height
        # Per (camera, samples), built when a scene first asks for it.
        self._lenses: dict[tuple[int, int], LensMap | None] = {}
        self.sensors = tuple(
            None if c.photometry.ideal and c.noise_sigma <= 0
            else Sensor(c, w, h, seed=seed * 2 + i + 1)
            for i, c in enumerate((unit.left, unit.right)))
        # Per camera, the last image's light as its sensor responds to it (the image itself
        # without a sensor) and what it was drawn from: a camera that has not moved (the
        # right one, all through a fixation) is not drawn again, only its noise is new.
        self._last: list[tuple[object, tuple, np.ndarray] | None] = [None, None]

    def lens(self, side: int, samples: int = 1) -> LensMap | None:
        """Camera ``side``'s (0 left, 1 right) remap at ``samples`` a pixel side; None
        where the image is drawn at the sensor directly (no distortion, one sample)."""
        key = (side, samples)
        if key not in self._lenses:
            cam = (self.unit.left, self.unit.right)[side]
            w, h = self.model.camera.width, self.model.camera.height
            self._lenses[key] = (lens_map(cam, w, h, samples)
                                 if cam.distorted or samples > 1 else None)
        return self._lenses[key]

    def renderers(self, scene: Scene) -> tuple[Imaging, Imaging]:
        """How each camera forms its images of ``scene``."""
        samples = scene.pixel_samples
        if self.unit.ideal and samples == 1:
            one = Imaging(Renderer(scene, self.model.camera), None)
            return one, one
        out = []
        for side, cam in enumerate((self.unit.left, self.unit.right)):
            lens = self.lens(side, samples)
            if lens is None:
                renderer = Renderer(scene, self.model.camera,
                                    intrinsics=(cam.fx, cam.fy, cam.cx, cam.cy))
            else:
                n = lens.samples
                renderer = Renderer(scene, self.model.camera, size=lens.canvas_size,
                                    intrinsics=(cam.fx * n, cam.fy * n, lens.canvas_cx,
                                                lens.canvas_cy))
            out.append(Imaging(renderer, lens))
        return out[0], out[1]

    def draw(self, renderers: tuple[Imaging, Imaging], joints: Mapping[str, float],
             motion: tuple[Mapping[str, float], Mapping[str, float]] | None = None, *,
             noise: bool = True, grey: bool = False,
             sides: tuple[str, ...] = ("left", "right")) -> tuple[Any, Any]:
        """The pair at the true ``joints``; ``motion``: the true joints at the exposure's
        start and end, when the head moved during it (blurred along the motion). Only the
        cameras of ``sides`` are drawn (a UniSight's one: the right); the other is None."""
        poses = true_camera_poses(self.model, self.unit, joints)
        moved = (None, None) if motion is None else tuple(zip(
            *(true_camera_poses(self.model, self.unit, m) for m in motion), strict=True))
        pair: list[Any] = []
        for i, cam in enumerate((self.unit.left, self.unit.right)):
            if ("left", "right")[i] not in sides:
                pair.append(None)
                continue
            shift = None
            if moved[i] is not None:
                start, end = moved[i]
                c = end.rotation @ start.rotation[2]
                shift = (float(cam.fx * c[0] / c[2]), float(cam.fy * c[1] / c[2]))
            key = (poses[i].rotation.tobytes(), poses[i].centre.tobytes(), shift, grey)
            last = self._last[i]
            sensor = self.sensors[i]
            if last is None or last[0] is not renderers[i] or last[1] != key:
                image = self._form(i, renderers[i], poses[i], shift, grey)
                light = image if sensor is None else sensor.photometry(image)
                last = self._last[i] = (renderers[i], key, light)
            pair.append(last[2].copy() if sensor is None else sensor.expose(last[2], noise))
        return pair[0], pair[1]

    def _form(self, i: int, imaging: Imaging, pose: CameraPose,
              shift: tuple[float, float] | None, grey: bool) -> np.ndarray:
        """Camera ``i``'s image on its sensor, before the sensor's photometry and noise."""
        lens = imaging.lens
        n = 1 if lens is None else lens.samples          # the canvas's pixels a sensor's
        blur = None if shift is None else (shift[0] * n, shift[1] * n)
        if lens is not None and lens.reads is not None:
            image = self._form_part(imaging.renderer, lens, pose, blur)
        else:
            image = imaging.renderer.render(pose)
            if blur is not None:
                image = motion_blur(image, blur)
            if lens is not None:
                image = lens.apply(image)
        if grey:
            image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        return image

    @staticmethod
    def _form_part(renderer: Renderer, lens: LensMap, pose: CameraPose,
                   blur: tuple[float, float] | None) -> np.ndarray:
        """The sensor's image through a float lens map, drawn and remapped only where the
        scene's tiles can reach (a board; the background elsewhere): the same pixels as
        the whole canvas's, at a fraction of the cost (the camera calibration's views:
        the board fills a third of one camera's image and little of the other's)."""
        image = renderer.blank(lens.sensor_size)
        extent = renderer.extent(pose)
        part = None if extent is None else lens.part(extent, blur_reach(blur))
        if part is None:
            return image
        (x0, y0, x1, y1), (wx0, wy0, wx1, wy1) = part
        drawn = renderer.render(pose, part[1])
        if blur is not None:
            drawn = motion_blur(drawn, blur)
        # The window in a canvas of the whole size, which the lens's maps index (zeros
        # elsewhere, never read: calloc's pages, untouched, cost nothing).
        canvas = np.zeros((lens.canvas_size[1], lens.canvas_size[0], *drawn.shape[2:]),
                          np.uint8)
        canvas[wy0:wy1, wx0:wx1] = drawn
        image[y0:y1, x0:x1] = lens.apply(canvas, part[0])
        return image

    def centre_ray(self, joints: Mapping[str, float],
                   pixel: tuple[float, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Where the right camera's raw ``pixel`` looks at the true ``joints`` (by default
        the image centre, the model's principal point, where an uncalibrated fixation puts
        the target): its optical centre and the ray's unit direction in the world."""
        _, right = true_camera_poses(self.model, self.unit, joints)
        spec = self.model.camera
        u, v = (spec.cx, spec.cy) if pixel is None else pixel
        if self.unit.ideal:
            return right.centre, right.ray(u, v, spec.focal_px, spec.cx, spec.cy)
        cam = self.unit.right
        x, y = undistort(np.array([(u - cam.cx) / cam.fx]),
                         np.array([(v - cam.cy) / cam.fy]), cam.dist)
        d = right.rotation.T @ np.array([x[0], y[0], 1.0])
        return right.centre, d / np.linalg.norm(d)

    def image_x(self, side: int, pose: CameraPose, point: np.ndarray) -> float:
        """The column at which camera ``side`` (0 left, 1 right) at ``pose`` images the
        world ``point``, through its true intrinsics and distortion."""
        if self.unit.ideal:
            spec = self.model.camera
            return float(project(pose, point, spec.focal_px, spec.cx, spec.cy)[0, 0])
        cam = (self.unit.left, self.unit.right)[side]
        x, y, z = pose.to_camera(np.atleast_2d(point))[0]
        xd, _ = distort(np.array([x / z]), np.array([y / z]), cam.dist)
        return float(cam.cx + cam.fx * xd[0])

    def centre_disparity(self, scene: Scene, joints: Mapping[str, float]) -> float:
        """The true disparity (x_left - x_right, px) of the scene point the right camera
        sees at the image centre, at the true ``joints``: what a vergence loop must bring
        to zero (NaN: nothing there)."""
        origin, ray = self.centre_ray(joints)
        hit = scene.ray_distance(origin, ray)
        if hit is None:
            return math.nan
        point = origin + hit[0] * ray
        left, right = true_camera_poses(self.model, self.unit, joints)
        return self.image_x(0, left, point) - self.image_x(1, right, point)
