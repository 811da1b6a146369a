"""The head model: axes, geometry, camera intrinsics and units.

It describes the hardware, so it lives with the drivers; vision, control and
depth take plain numbers from it. Angles are degrees at every interface;
counts exist only inside a backend, converted here.

Conventions: vergence angles are positive when the camera turns inward
(towards the other camera). Pan positive turns the head to the right, tilt
positive looks up. The world frame (see ``headd.drivers.kinematics``) has x to the
right, y up and z forward at pan = tilt = 0.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

AXIS_NAMES: tuple[str, ...] = ("pan", "tilt", "left_vergence", "right_vergence")

# The heads headd runs, by the axes they have: a BiSight vergence head on a UniSight
# pan/tilt base, the UniSight base alone, the BiSight head on a fixed mount. An axis a
# head has not is fixed at FIXED_DEG (the mount's zero): the kinematics take it as a
# joint that never moves.
HEAD_SHAPES: dict[str, tuple[str, ...]] = {
    "bisight-on-unisight": AXIS_NAMES,
    "unisight": ("pan", "tilt"),
    "bisight": ("left_vergence", "right_vergence"),
}
FIXED_DEG = 0.0
SIDES: tuple[str, ...] = ("left", "right")     # a head's cameras, when it has two

# How far a position read back may lie beyond a soft limit before it cannot be true: the
# limit switches sit a little beyond the soft limits (2 deg on the simulator), and an axis
# that trips one stops a little further on.
DEFAULT_POSITION_MARGIN_DEG = 5.0

# The longest a move may take: an axis's jog speed is at least its whole soft range in
# this time (a move at 1e-300 of its speed would never end, and hold the daemon busy).
MAX_MOVE_S = 600.0


@dataclass(frozen=True)
class AxisSpec:
    """One motor axis: where it is wired, its units and its limits."""

    name: str
    motor: int                 # controller motor number (#1..#4) or Modbus device id
    counts_per_deg: float      # encoder counts per degree of joint angle
    min_deg: float             # soft limits, checked before any command is sent
    max_deg: float
    speed_deg_s: float         # default (and largest allowed) jog speed
    accel_deg_s2: float        # default (and largest allowed) jog acceleration

    def to_counts(self, deg: float) -> float:
        return deg * self.counts_per_deg

    def to_deg(self, counts: float) -> float:
        return counts / self.counts_per_deg

    @property
    def resolution_deg(self) -> float:
        return 1.0 / self.counts_per_deg

    def nearest_count_deg(self, deg: float) -> float:
        """``deg`` at the nearest whole encoder count: where a servo that holds its
        encoder can stop, and so where its shaft is what the reading says."""
        return self.to_deg(round(self.to_counts(deg)))

    def within_limits(self, deg: float) -> bool:
        return math.isfinite(deg) and self.min_deg <= deg <= self.max_deg

    @property
    def min_speed_deg_s(self) -> float:
        """The slowest jog speed allowed: its whole soft range in ``MAX_MOVE_S``."""
        return (self.max_deg - self.min_deg) / MAX_MOVE_S


@dataclass(frozen=True)
class CameraSpec:
    """Pinhole intrinsics shared by both cameras of the head."""

    width: int
    height: int
    focal_mm: float
    pixel_pitch_mm: float

    @property
    def focal_px(self) -> float:
        return self.focal_mm / self.pixel_pitch_mm

    @property
    def cx(self) -> float:
        return (self.width - 1) / 2.0

    @property
    def cy(self) -> float:
        return (self.height - 1) / 2.0


@dataclass(frozen=True)
class HeadGeometry:
    """Baseline between the vergence rotation centres, and where the optical
    centre sits in front of its rotation centre along the optical axis
    (the humanoid head: r + f; 0 for the Kiel head)."""

    baseline_mm: float
    optical_offset_mm: float


@dataclass(frozen=True)
class GeometryUncertainty:
    """How well a calibrated head's geometry is known: the standard errors of its
    baseline and of each vergence zero (left, right). A preset's is zero: taken as exact."""

    baseline_mm: float = 0.0
    vergence_zero_deg: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class HeadModel:
    name: str
    axes: dict[str, AxisSpec]
    geometry: HeadGeometry
    camera: CameraSpec
    description: str = ""
    uncertainty: GeometryUncertainty = GeometryUncertainty()

    def axis(self, name: str) -> AxisSpec:
        try:
            return self.axes[name]
        except KeyError:
            raise KeyError(unknown_axis(name, self)) from None

    def with_axes(self, axes: dict[str, AxisSpec]) -> HeadModel:
        return replace(self, axes=dict(axes))

    @property
    def shape(self) -> str:
        """The name of the head's shape in :data:`HEAD_SHAPES`."""
        names = tuple(n for n in AXIS_NAMES if n in self.axes)
        return next((s for s, axes in HEAD_SHAPES.items() if axes == names), "custom")

    @property
    def camera_sides(self) -> tuple[str, ...]:
        """The cameras the head carries when it has any: a verging pair, or on a head
        without vergence (a UniSight) one camera, the right one (where a BiSight's would
        sit: half the baseline right of the pan axis, looking along the head's axis)."""
        return ("right",) if self.missing("left_vergence", "right_vergence") else SIDES

    def missing(self, *names: str) -> list[str]:
        """Those of ``names`` this head has no axis for."""
        return [n for n in names if n not in self.axes]

    def present(self, joints: Mapping[str, float]) -> dict[str, float]:
        """Those of ``joints`` the head has an axis for: what a move of a plan sends."""
        return {n: float(v) for n, v in joints.items() if n in self.axes}

    def joints(self, readings: Mapping[str, float]) -> dict[str, float]:
        """All four joints: ``readings`` of the axes the head has (each required), and
        :data:`FIXED_DEG` for those it has not."""
        return {n: float(readings[n]) if n in self.axes else FIXED_DEG for n in AXIS_NAMES}


def shown_deg(deg: float, decimals: int) -> str:
    """An angle for a message: ``decimals`` places where it is a plausible angle, else
    in exponent form (1e308 degrees is not written out in 309 digits)."""
    return f"{deg:.{decimals}f}" if abs(deg) < 1e6 else f"{deg:.6g}"


def unknown_axis(name: object, model: HeadModel) -> str:
    """Why ``name`` is no axis of ``model``, in words: not an axis at all, or one this
    head has not (a UniSight has no vergence)."""
    has = ", ".join(model.axes)
    if name in AXIS_NAMES:
        return f"this head ({model.shape}) has no {name} axis; its axes are {has}"
    return f"unknown axis {name!r}; this head's axes are {has}"


def _axes(pan: tuple, tilt: tuple, verg: tuple) -> dict[str, AxisSpec]:
    """Build the four-axis table from (counts/deg, min, max, speed, accel) rows."""
    rows = {"pan": (1, *pan), "tilt": (2, *tilt), "left_vergence": (3, *verg),
            "right_vergence": (4, *verg)}
    return {name: AxisSpec(name, *row) for name, row in rows.items()}


# The Kiel head of Hansen & Sommer: TRC BiSight on UniSight, B = 250 mm, 512x480,
# vergence resolution 0.006 deg. The paper gives neither the lens nor the axes'
# speeds; we assume an 8 mm lens on an 11.4 um-pitch sensor (about 700 px focal
# length, 40 deg field) and light vergence axes (300 deg/s, 3000 deg/s^2), to be
# replaced by the real unit's calibration and drive settings.
KIEL = HeadModel(
    name="kiel",
    description="TRC BiSight/UniSight head of Hansen & Sommer (Kiel), B = 250 mm",
    axes=_axes(
        pan=(200.0, -90.0, 90.0, 90.0, 360.0),
        tilt=(200.0, -45.0, 45.0, 90.0, 360.0),
        verg=(1.0 / 0.006, -30.0, 45.0, 300.0, 3000.0),
    ),
    geometry=HeadGeometry(baseline_mm=250.0, optical_offset_mm=0.0),
    camera=CameraSpec(width=512, height=480, focal_mm=8.0, pixel_pitch_mm=0.0114),
)

# The humanoid head of Interaction Range: b = 65 mm, f = 5.4 mm, r = 18.75 mm, 400x300 px,
# vergence resolution 0.18 deg, pixel pitch ~0.0176 mm (implied by its Table II).
HUMANOID = HeadModel(
    name="humanoid",
    description="4-DoF humanoid head of Interaction Range, b = 65 mm, f = 5.4 mm, r = 18.75 mm",
    axes=_axes(
        pan=(1.0 / 0.18, -60.0, 60.0, 60.0, 300.0),
        tilt=(1.0 / 0.18, -30.0, 30.0, 60.0, 300.0),
        verg=(1.0 / 0.18, -25.0, 35.0, 90.0, 900.0),
    ),
    geometry=HeadGeometry(baseline_mm=65.0, optical_offset_mm=18.75 + 5.4),
    camera=CameraSpec(width=400, height=300, focal_mm=5.4, pixel_pitch_mm=0.0176),
)

HEAD_MODELS: dict[str, HeadModel] = {KIEL.name: KIEL, HUMANOID.name: HUMANOID}
# Earlier names, still accepted: "seed001" was the humanoid head's name before the presets
# were named after their heads.
HEAD_MODEL_ALIASES: dict[str, str] = {"seed001": HUMANOID.name}


def head_model(name: str) -> HeadModel:
    """The preset named ``name`` (or one of its aliases)."""
    try:
        return HEAD_MODELS[HEAD_MODEL_ALIASES.get(name, name)]
    except KeyError:
        known = ", ".join([*HEAD_MODELS, *HEAD_MODEL_ALIASES])
        raise KeyError(f"unknown head model {name!r}; presets are {known}") from None
