"""Scenes as data: textured rectangles in the world (mm), and the procedural textures.

A scene is a list of :class:`Surface` — flat textured rectangles (walls, posters, a
door, cupboard and box faces) — built by a function from a few numbers and a seed,
so that every run of a scene is the same. World frame as in ``headd.drivers.kinematics``:
origin at the head's cyclopean point, x right, y up, z forward.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np

from headd.sim.names import SCENES, TEXTURE_SETS
from headd.sim.photos import photo_texture

TEXEL_MM = 4.0           # texture resolution of the scenes
TILE_MM = 1500.0         # big surfaces are cut into tiles, each with its own mip level


# ---- textures -------------------------------------------------------------------------------
def pink_noise(rows: int, cols: int, rng: np.random.Generator, *, scales: tuple[float, ...] =
               (1, 2, 4, 8, 16, 32)) -> np.ndarray:
    """Noise with about equal energy at each scale (like natural images), zero mean, unit
    std. The coarse scales are made at a lower resolution and enlarged: they are smooth,
    and it makes a wall's texture in milliseconds instead of a second."""
    total = np.zeros((rows, cols), np.float32)
    for s in scales:
        k = max(1, int(s // 2))
        small = rng.standard_normal((max(2, rows // k), max(2, cols // k))).astype(np.float32)
        layer = cv2.GaussianBlur(small, (0, 0), s / k)
        if k > 1:
            layer = cv2.resize(layer, (cols, rows), interpolation=cv2.INTER_CUBIC)
        total += layer / (layer.std() + 1e-9)
    return (total - total.mean()) / (total.std() + 1e-9)


def _to_u8(values: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(values), 0, 255).astype(np.uint8)


def wall_texture(rows: int, cols: int, rng: np.random.Generator, mean: float = 150.0,
                 contrast: float = 14.0) -> np.ndarray:
    """Painted plaster: little structure, but some at every scale."""
    return _to_u8(mean + contrast * pink_noise(rows, cols, rng))


def poster_texture(rows: int, cols: int, rng: np.random.Generator) -> np.ndarray:
    """A poster: strong blobs and bars of many sizes on a textured ground."""
    img = 120 + 45 * pink_noise(rows, cols, rng)
    for _ in range(int(rows * cols / 2500)):
        h, w = (int(x) for x in rng.integers(4, max(6, min(rows, cols) // 4), 2))
        y, x = int(rng.integers(0, max(1, rows - h))), int(rng.integers(0, max(1, cols - w)))
        img[y:y + h, x:x + w] = rng.uniform(10, 245)
    return _to_u8(cv2.GaussianBlur(img.astype(np.float32), (0, 0), 0.8))


def wood_texture(rows: int, cols: int, rng: np.random.Generator) -> np.ndarray:
    """Cupboard fronts: vertical grain, panels, noise."""
    x = np.arange(cols, dtype=np.float32)
    grain = 18 * np.sin(2 * math.pi * x / rng.uniform(9, 15))[None, :]
    img = 110 + grain + 22 * pink_noise(rows, cols, rng)
    for frac in (0.0, 0.5):
        x0 = int(frac * cols)
        img[:, x0:x0 + 4] -= 60
    img[:4, :] -= 60
    img[-4:, :] -= 60
    return _to_u8(img)


def door_texture(rows: int, cols: int, rng: np.random.Generator) -> np.ndarray:
    img = 95 + 20 * pink_noise(rows, cols, rng)
    for (y0, y1) in ((0.08, 0.45), (0.55, 0.92)):
        a, b = int(y0 * rows), int(y1 * rows)
        img[a:b, int(0.15 * cols):int(0.85 * cols)] += 35
    img[int(0.5 * rows):int(0.5 * rows) + 12, int(0.8 * cols):int(0.9 * cols)] = 230   # handle
    return _to_u8(img)


def window_texture(rows: int, cols: int, rng: np.random.Generator) -> np.ndarray:
    img = 200 + 25 * pink_noise(rows, cols, rng)            # sky and what lies beyond
    for frac in np.linspace(0, 1, 4):
        x0 = min(cols - 8, int(frac * (cols - 8)))
        img[:, x0:x0 + 8] = 60
    for frac in np.linspace(0, 1, 3):
        y0 = min(rows - 8, int(frac * (rows - 8)))
        img[y0:y0 + 8, :] = 60
    return _to_u8(img)


def plain_texture(rows: int, cols: int, rng: np.random.Generator) -> np.ndarray:
    """No texture at all (for the textureless tests)."""
    return np.full((rows, cols), 128, np.uint8)


TEXTURES: dict[str, Callable[[int, int, np.random.Generator], np.ndarray]] = {
    "wall": wall_texture, "poster": poster_texture, "wood": wood_texture,
    "door": door_texture, "window": window_texture, "plain": plain_texture,
    "noise": lambda r, c, rng: _to_u8(128 + 50 * pink_noise(r, c, rng)),
}

def check_textures(textures: str) -> None:
    """Raise ValueError unless ``textures`` is one of :data:`TEXTURE_SETS`."""
    if textures not in TEXTURE_SETS:
        raise ValueError(f"unknown textures {textures!r}; allowed: {', '.join(TEXTURE_SETS)}")


def texture_maker(texture: str, textures: str = "procedural"
                  ) -> Callable[[int, int, np.random.Generator], np.ndarray]:
    """What makes ``texture`` (a name of :data:`TEXTURES`) in the set ``textures``."""
    check_textures(textures)
    if textures == "photos" and texture != "plain":
        return photo_texture
    return TEXTURES[texture]


# ---- surfaces -------------------------------------------------------------------------------
@dataclass
class Surface:
    """A textured rectangle. Texture pixel (col, row) sits at
    ``origin + col * texel_mm * u + row * texel_mm * v``; it is seen from the side the
    normal u x v points to."""

    name: str
    origin: np.ndarray
    u: np.ndarray
    v: np.ndarray
    width_mm: float
    height_mm: float
    texture: np.ndarray
    texel_mm: float = TEXEL_MM
    mips: list[np.ndarray] = field(default_factory=list, repr=False)

    def __post_init__(self) -> None:
        self.origin = np.asarray(self.origin, float)
        self.u = np.asarray(self.u, float) / np.linalg.norm(self.u)
        self.v = np.asarray(self.v, float) / np.linalg.norm(self.v)
        if not self.mips:
            self.mips = [self.texture]
            while min(self.mips[-1].shape) > 8 and len(self.mips) < 7:
                self.mips.append(cv2.pyrDown(self.mips[-1]))
        self.normal = np.cross(self.u, self.v)
        o, a, b = self.origin, self.u * self.width_mm, self.v * self.height_mm
        self.corners = np.array([o, o + a, o + a + b, o + b])

    @property
    def centre(self) -> np.ndarray:
        return self.origin + 0.5 * (self.u * self.width_mm + self.v * self.height_mm)

    def hit(self, origin: np.ndarray, direction: np.ndarray) -> float | None:
        """Distance along a ray (unit direction) to this rectangle, or None."""
        n = self.normal
        denom = float(n @ direction)
        if abs(denom) < 1e-12:
            return None
        t = float(n @ (self.origin - origin)) / denom
        if t <= 0:
            return None
        p = origin + t * direction - self.origin
        s, r = float(p @ self.u), float(p @ self.v)
        if 0 <= s <= self.width_mm and 0 <= r <= self.height_mm:
            return t
        return None

    def tiles(self, size_mm: float = TILE_MM) -> list[Surface]:
        """This surface cut into tiles of at most ``size_mm`` (same texture, same place)."""
        nx = max(1, math.ceil(self.width_mm / size_mm))
        ny = max(1, math.ceil(self.height_mm / size_mm))
        if nx == ny == 1:
            return [self]
        rows, cols = self.texture.shape[:2]
        out = []
        for i in range(nx):
            for j in range(ny):
                c0, c1 = i * cols // nx, (i + 1) * cols // nx
                r0, r1 = j * rows // ny, (j + 1) * rows // ny
                origin = self.origin + c0 * self.texel_mm * self.u + r0 * self.texel_mm * self.v
                # One texel of overlap, so that no crack opens between tiles.
                tex = self.texture[r0:min(rows, r1 + 1), c0:min(cols, c1 + 1)]
                out.append(Surface(f"{self.name}[{i},{j}]", origin, self.u, self.v,
                                   tex.shape[1] * self.texel_mm, tex.shape[0] * self.texel_mm,
                                   np.ascontiguousarray(tex), self.texel_mm))
        return out


def rectangle(name: str, top_left: tuple[float, float, float], right: tuple[float, float, float],
              down: tuple[float, float, float], width_mm: float, height_mm: float, texture: str,
              rng: np.random.Generator, texel_mm: float = TEXEL_MM,
              textures: str = "procedural") -> Surface:
    cols = max(2, int(round(width_mm / texel_mm)))
    rows = max(2, int(round(height_mm / texel_mm)))
    return Surface(name, np.array(top_left, float), np.array(right, float),
                   np.array(down, float), width_mm, height_mm,
                   texture_maker(texture, textures)(rows, cols, rng), texel_mm)


def box(name: str, centre: tuple[float, float, float], size: tuple[float, float, float],
        texture: str, rng: np.random.Generator, textures: str = "procedural"
        ) -> list[Surface]:
    """An axis-aligned box's six faces, each facing outwards."""
    cx, cy, cz = centre
    sx, sy, sz = (s / 2 for s in size)
    x0, x1, y0, y1, z0, z1 = cx - sx, cx + sx, cy - sy, cy + sy, cz - sz, cz + sz
    w, h, d = size
    down = (0, -1, 0)
    return [
        rectangle(f"{name}.front", (x0, y1, z0), (1, 0, 0), down, w, h, texture, rng,
                  textures=textures),
        rectangle(f"{name}.back", (x1, y1, z1), (-1, 0, 0), down, w, h, texture, rng,
                  textures=textures),
        rectangle(f"{name}.left", (x0, y1, z1), (0, 0, -1), down, d, h, texture, rng,
                  textures=textures),
        rectangle(f"{name}.right", (x1, y1, z0), (0, 0, 1), down, d, h, texture, rng,
                  textures=textures),
        rectangle(f"{name}.top", (x0, y1, z1), (1, 0, 0), (0, 0, -1), w, d, texture, rng,
                  textures=textures),
        rectangle(f"{name}.bottom", (x0, y0, z0), (1, 0, 0), (0, 0, 1), w, d, texture, rng,
                  textures=textures),
    ]


@dataclass
class Scene:
    name: str
    surfaces: list[Surface]
    background: int = 0
    description: str = ""
    tiles: list[Surface] = field(default_factory=list, repr=False)
    # Points a pixel side at which the sensor integrates the image (headd.sim.optics):
    # more for a calibration board, whose corners must be true to 0.005 px.
    pixel_samples: int = 1

    def __post_init__(self) -> None:
        if not self.tiles:
            self.tiles = [t for s in self.surfaces for t in s.tiles()]
        # Colour when any texture has it; grey textures are then drawn in grey (the
        # renderer warps them in one channel and repeats it: a third of the work).
        self.colour = any(s.texture.ndim == 3 for s in self.surfaces)

    def ray_distance(self, origin: np.ndarray, direction: np.ndarray) -> tuple[float, str] | None:
        """The nearest surface along a ray: (distance mm, surface name), or None."""
        direction = np.asarray(direction, float) / np.linalg.norm(direction)
        best: tuple[float, str] | None = None
        for s in self.surfaces:
            t = s.hit(np.asarray(origin, float), direction)
            if t is not None and (best is None or t < best[0]):
                best = (t, s.name)
        return best


# ---- the scenes -----------------------------------------------------------------------------
def plane_scene(distance_mm: float = 2000.0, texture: str = "noise", seed: int = 0,
                half_width_mm: float | None = None, textures: str = "procedural") -> Scene:
    """One fronto-parallel textured plane at ``distance_mm`` in front of the head."""
    rng = np.random.default_rng(seed)
    half = half_width_mm or max(1500.0, distance_mm * 1.2)
    wall = rectangle("plane", (-half, half, distance_mm), (1, 0, 0), (0, -1, 0), 2 * half,
                     2 * half, texture, rng, texel_mm=max(1.0, distance_mm / 1000.0),
                     textures=textures)
    return Scene(f"plane@{distance_mm:g}", [wall], description="one textured plane")


def lab_scene(seed: int = 0, textures: str = "procedural") -> Scene:
    """A room like the paper's lab: walls 2.4-6 m from the head, posters, cupboards, a door,
    a window, a clipboard, and boxes standing in front; ``textures``: a set of
    :data:`TEXTURE_SETS`."""
    rng = np.random.default_rng(seed)
    floor_y, ceil_y = -1200.0, 1600.0
    height = ceil_y - floor_y
    left_x, right_x, front_z, back_z = -2600.0, 2400.0, 5900.0, -1500.0
    down = (0, -1, 0)
    s: list[Surface] = [
        rectangle("front wall", (left_x, ceil_y, front_z), (1, 0, 0), down, right_x - left_x,
                  height, "wall", rng, textures=textures),
        rectangle("left wall", (left_x, ceil_y, back_z), (0, 0, 1), down, front_z - back_z,
                  height, "wall", rng, textures=textures),
        rectangle("right wall", (right_x, ceil_y, front_z), (0, 0, -1), down, front_z - back_z,
                  height, "wall", rng, textures=textures),
        rectangle("back wall", (right_x, ceil_y, back_z), (-1, 0, 0), down, right_x - left_x,
                  height, "wall", rng, textures=textures),
        rectangle("floor", (left_x, floor_y, front_z), (1, 0, 0), (0, 0, -1), right_x - left_x,
                  front_z - back_z, "noise", rng, textures=textures),
        rectangle("ceiling", (left_x, ceil_y, back_z), (1, 0, 0), (0, 0, 1), right_x - left_x,
                  front_z - back_z, "wall", rng, textures=textures),
        # The left wall: a door and a clipboard.
        rectangle("door", (left_x + 3, 900, 700), (0, 0, 1), down, 900, 2100, "door", rng,
                  textures=textures),
        rectangle("clipboard", (left_x + 3, 500, 2300), (0, 0, 1), down, 1100, 800, "poster",
                  rng, textures=textures),
        rectangle("poster left", (left_x + 3, 700, 3900), (0, 0, 1), down, 1200, 900, "poster",
                  rng, textures=textures),
        # The front wall: posters between the cupboards.
        rectangle("poster front", (-1500, 800, front_z - 3), (1, 0, 0), down, 1400, 1000,
                  "poster", rng, textures=textures),
        # The right wall: a window.
        rectangle("window", (right_x - 3, 900, 3600), (0, 0, -1), down, 2200, 1400, "window",
                  rng, textures=textures),
        rectangle("poster right", (right_x - 3, 600, 1400), (0, 0, -1), down, 900, 800,
                  "poster", rng, textures=textures),
    ]
    s += box("cupboard left", (-2150, -200, 5550), (800, 2000, 600), "wood", rng, textures)
    s += box("cupboard front", (900, -250, 5600), (1600, 1900, 560), "wood", rng, textures)
    s += box("crate", (1000, -400, 3900), (700, 1600, 600), "poster", rng, textures)
    s += box("cabinet", (1650, -450, 2300), (700, 1500, 600), "wood", rng, textures)
    return Scene("lab", s, description="a room like the Kiel lab of Hansen & Sommer")


@lru_cache(maxsize=8)
def build_scene(name: str, seed: int = 0, distance_mm: float = 2000.0,
                textures: str = "procedural") -> Scene:
    """A scene by name: 'lab', 'plane' (at ``distance_mm``), 'blank' (textureless), or
    'board' (the head calibration's target where it stands by default); the lab and the
    plane textured by ``textures`` (:data:`TEXTURE_SETS`; the blank and the board have
    their own)."""
    if name == "lab":
        return lab_scene(seed, textures)
    if name == "plane":
        return plane_scene(distance_mm, seed=seed, textures=textures)
    if name == "blank":
        return plane_scene(distance_mm, texture="plain", seed=seed)
    if name == "board":
        return head_board_scene()
    raise ValueError(f"unknown scene {name!r}; scenes are {', '.join(SCENES)}")


# The 'board' scene: headd calibrate head's default target (9x6 inner corners, 25 mm
# squares) standing 1 m straight ahead of the base, facing it, as docs/calibration.md
# tells an operator to set it (tests/sim/test_render.py checks these are those defaults).
HEAD_BOARD = (9, 6, 25.0)
HEAD_BOARD_DISTANCE_MM = 1000.0


def head_board_scene(board: Chessboard | None = None,
                     distance_mm: float = HEAD_BOARD_DISTANCE_MM) -> Scene:
    """The head calibration's board (by default ``HEAD_BOARD``) ``distance_mm`` straight
    ahead of the base, facing it, upright."""
    return chessboard_scene(board or Chessboard(*HEAD_BOARD),
                            np.array([0.0, 0.0, distance_mm]), np.eye(3))



# ---- a calibration target --------------------------------------------------------------------
# Few texels a square: a board is seen at 2-3 px a texel, magnified, where bilinear
# interpolation puts every edge where it is; at 64 texels a square it was minified, and
# aliased on tilted boards (corner RMS 0.08 px against 0.035 px).
BOARD_TEXELS_PER_SQUARE = 8
BOARD_MARGIN_SQUARES = 1         # the white border a detector needs around the squares
BOARD_BLACK, BOARD_WHITE = 25, 230
# A board's images integrated at 4 x 4 points a pixel (headd.sim.optics says why): with
# 3 x 3 and 5 x 5 the calibrated principal points of units 1-3 agreed to 0.07 px; with
# one sample they were up to 0.53 px from those.
BOARD_PIXEL_SAMPLES = 4


@dataclass(frozen=True)
class Chessboard:
    """A printed chessboard of ``columns`` x ``rows`` inner corners and squares of
    ``square_mm``, on a white margin of one square."""

    columns: int
    rows: int
    square_mm: float

    @property
    def texel_mm(self) -> float:
        # Its own texel, not the scenes' 4 mm: a square's edges must be sharp to a
        # fraction of a pixel for the corners to be where the board says.
        return self.square_mm / BOARD_TEXELS_PER_SQUARE

    def corners(self, centre: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        """The world positions (N, 3) of the inner corners, row by row, of the board
        whose corner grid is centred on ``centre`` and turned by ``rotation`` (world to
        world) from facing the head upright: its rows along +x, its columns down -y."""
        across, down = self.corner_terms(rotation)
        return np.asarray(centre, float) + across + down

    def corner_terms(self, rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The corners' offsets (N, 3) from the grid's centre along the board's rows and
        down its columns, turned by ``rotation``: :meth:`corners` is their sum with the
        centre (for many centres of one rotation, the same values)."""
        i, j = np.meshgrid(np.arange(self.columns), np.arange(self.rows))
        x = (i.ravel() - (self.columns - 1) / 2) * self.square_mm
        y = (j.ravel() - (self.rows - 1) / 2) * self.square_mm
        right, down = rotation @ np.array([1.0, 0, 0]), rotation @ np.array([0, -1.0, 0])
        return x[:, None] * right, y[:, None] * down


@lru_cache(maxsize=8)
def chessboard_texture(board: Chessboard) -> np.ndarray:
    """The board's squares (the first one black) on their white margin, whole squares of
    :data:`BOARD_TEXELS_PER_SQUARE` texels, so that every mip level halves it exactly."""
    n, m = BOARD_TEXELS_PER_SQUARE, BOARD_MARGIN_SQUARES
    cols, rows = board.columns + 1 + 2 * m, board.rows + 1 + 2 * m
    j, i = np.mgrid[0:rows, 0:cols]
    squares = np.where((i + j) % 2 == 0, BOARD_BLACK, BOARD_WHITE).astype(np.uint8)
    inside = (i >= m) & (i < cols - m) & (j >= m) & (j < rows - m)
    squares[~inside] = BOARD_WHITE
    return np.kron(squares, np.ones((n, n), np.uint8))


def chessboard_scene(board: Chessboard, centre: np.ndarray, rotation: np.ndarray,
                     background: int = 70) -> Scene:
    """The board alone before a plain grey background, placed as
    :meth:`Chessboard.corners` says."""
    texture = chessboard_texture(board)
    texel = board.texel_mm
    # A square's edge lies half a texel before its first texel (the texels are samples
    # at their centres), so the corner grid's centre is where the texture says.
    n, m = BOARD_TEXELS_PER_SQUARE, BOARD_MARGIN_SQUARES
    grid_centre = np.array([m + (board.columns + 1) / 2, m + (board.rows + 1) / 2]) * n - 0.5
    right, down = rotation @ np.array([1.0, 0, 0]), rotation @ np.array([0, -1.0, 0])
    origin = np.asarray(centre, float) - texel * (grid_centre[0] * right + grid_centre[1] * down)
    rows, cols = texture.shape
    surface = Surface("chessboard", origin, right, down, cols * texel, rows * texel, texture,
                      texel, mips=_chessboard_mips(board))
    return Scene(f"chessboard {board.columns}x{board.rows}", [surface], background=background,
                 description="a calibration chessboard", pixel_samples=BOARD_PIXEL_SAMPLES)


@lru_cache(maxsize=8)
def _chessboard_mips(board: Chessboard) -> list[np.ndarray]:
    mips = [chessboard_texture(board)]
    while min(mips[-1].shape) > 8 and len(mips) < 7:
        mips.append(cv2.pyrDown(mips[-1]))
    return mips

# ---- Interaction Range's linear unit ------------------------------------------------------------
@dataclass(frozen=True)
class RailObject:
    """One of the ten objects the linear unit carries: known width, a distinct colour, and
    the placement error its carrier platform has (Interaction Range §III-B: within about +-3 cm)."""

    name: str
    width_mm: float
    height_mm: float
    hue: int                       # OpenCV hue, 0..179
    placement_error_mm: float


def rail_objects(seed: int = 0) -> list[RailObject]:
    rng = np.random.default_rng(1000 + seed)
    widths = [62, 70, 78, 84, 90, 94, 100, 106, 112, 120]     # mean 91.6 mm (paper: ~90)
    return [RailObject(f"object {i}", float(w), float(w) * rng.uniform(0.8, 1.3),
                       int(i * 18), float(rng.uniform(-30.0, 30.0)))
            for i, w in enumerate(widths)]


def coloured_texture(rows: int, cols: int, rng: np.random.Generator, hue: int,
                     textures: str = "procedural") -> np.ndarray:
    """A saturated colour with texture in its brightness: procedural, at every scale from 2
    to 32 texels (for the stereo cues: a far object still shows its coarse structure), or
    a photo crop's (an object printed with a photograph)."""
    if textures == "photos":
        brightness = photo_texture(rows, cols, rng).astype(np.float32)
    else:
        brightness = 140 + 60 * pink_noise(rows, cols, rng, scales=(2, 4, 8, 16, 32))
    # No darker than 30: the hue of a darker pixel is noise, and the segmentation drops it.
    value = np.clip(brightness, 30, 255)
    # Saturation 165: a toy's colour, bright enough in grey (a saturated blue would be a
    # dark patch whose texture the confidence rule drops beside its own bright outline).
    hsv = np.dstack([np.full((rows, cols), hue, np.uint8), np.full((rows, cols), 165, np.uint8),
                     value.astype(np.uint8)])
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)


@dataclass(frozen=True)
class _RailBackground:
    """What stays in front of the head while the linear unit carries its objects: the
    wall and the rail, and the tiles they are drawn in."""

    surfaces: tuple[Surface, ...]
    tiles: tuple[Surface, ...]


@lru_cache(maxsize=4)
def _linear_unit_background(seed: int, textures: str) -> _RailBackground:
    rng = np.random.default_rng(seed)
    # A painted lab wall: the objects, not the background, carry the strong texture.
    # With photographs, the wall is as busy as they are.
    image = (photo_texture(1333, 1667, rng) if textures == "photos" else
             wall_texture(1333, 1667, rng, mean=110.0))
    wall = Surface("wall", np.array([-2500.0, 2000.0, 2600.0]), np.array([1.0, 0, 0]),
                   np.array([0, -1.0, 0]), 5000, 4000, image, 3.0)
    rail = rectangle("rail", (-30, -90, 3000), (1, 0, 0), (0, 0, -1), 60, 3000 - 150,
                     "wall", rng, texel_mm=3.0, textures=textures)
    # The wall faces the head square on: one mip level serves all of it at every gaze of
    # the experiment, so it is drawn whole (in 12 tiles it cost 12 draws a frame, and
    # each tile's seam resampled its own edge); the rail runs from near to far.
    return _RailBackground((wall, rail), (wall, *rail.tiles()))


@lru_cache(maxsize=32)
def _object_texture(obj: RailObject, seed: int, textures: str) -> np.ndarray:
    rng = np.random.default_rng((seed, obj.hue))
    return coloured_texture(max(2, int(round(obj.height_mm))), max(2, int(round(obj.width_mm))),
                            rng, obj.hue, textures)


def linear_unit_scene(obj: RailObject, platform_mm: float, seed: int = 0,
                      textures: str = "procedural") -> Scene:
    """``obj`` on the carrier at ``platform_mm`` from the head (its front face at the
    platform's distance plus the object's placement error), in front of a textured wall;
    ``textures``: a set of :data:`TEXTURE_SETS`. The wall, the rail and each object's
    texture are made once and reused."""
    check_textures(textures)
    z = platform_mm + obj.placement_error_mm
    w, h = obj.width_mm, obj.height_mm
    front = Surface(obj.name, np.array([-w / 2, h / 2, z]), np.array([1.0, 0, 0]),
                    np.array([0, -1.0, 0]), w, h, _object_texture(obj, seed, textures), 1.0)
    background = _linear_unit_background(seed, textures)
    return Scene(f"linear-unit {obj.name}@{platform_mm:g}", [front, *background.surfaces],
                 description="the linear unit of Interaction Range carrying one object",
                 tiles=[front, *background.tiles])
