"""A simulated unit: one physical head's hidden imperfections, drawn from its number.

headd believes the head model (``headd.drivers.model``): two identical pinhole cameras,
principal points at the image centres, no distortion, encoders whose zero is the
parallel, straight-ahead pose. A real unit differs from that in every part, and the
simulator renders through the unit's truth (:mod:`headd.sim.true_kinematics`,
:mod:`headd.sim.optics`). Unit 0 is the ideal head, exactly the model; unit N >= 1 draws
its parameters from a generator seeded by N, within these tolerances (realistic for a
TRC-class head with 6-8 mm C-mount lenses on 1/2" sensors):

========================== ============== =================================================
parameter                  drawn in       why
========================== ============== =================================================
fx (each camera)           +-2.7 %        a stock lens's focal length is within a few % of
fy                         fx +-0.3 %     its nominal; square pixels, a grabber's clock
                                          stretches one way by a fraction of a %
cx, cy                     +-15 px        the lens mount centred on the sensor to 0.2 mm
                                          (15 px of 11.4 um)
k1                         [-0.35, 0.05]  barrel distortion of 6-8 mm lenses over a 1/2"
k2                         [-0.05, 0.20]  field: up to a few % at the corners
p1, p2                     +-0.002        a lens element decentred by some 10 um
k3                         0              no sixth-order term over this field
mounting roll, pitch, yaw  +-1.5 deg      a camera body screwed onto its vergence platform
                                          without an alignment fixture
optical-centre offset      +-2 mm         where the lens's entrance pupil sits relative to
                                          the vergence axis (lateral, vertical, along it)
baseline                   +-2 mm         machining and bearing seats
encoder zero (each axis)   +-2 deg        where the home switch or index pulse lies from
                                          the true parallel / straight-ahead / level pose
tilt axis to baseline      +-3 mm         the vergence axes' line above (and in front of)
                                          the tilt axis, up and forward
pan axis lean              +-0.3 deg      the base on its table, forward and sideways
gain                       +-15 %         iris and amplifier settings differ per camera
offset                     +-10 grey      black level
gamma                      0.9-1.1        the sensor's and digitiser's response
vignetting                 5-30 %         light lost in the image corners (quadratic
                                          in the radius)
sensor noise sigma         1-3 grey       an 8-bit CCD at lab illumination
exposure                   4-12 ms        indoor light at 25 fps: motion blurs the image
                                          while an axis moves
frame latency              1-2 periods    frame transfer and the grabber's DMA, from the
                                          middle of the exposure to delivery
========================== ============== =================================================

A drawn distortion that is not invertible over the whole image (whose mapping folds over
before the image's corners) is drawn again: only a wide field, like the humanoid head's,
ever needs it. Nothing outside ``headd.sim`` reads a unit's truth, except ``headd sim
truth --unit N``, which prints :func:`headd.sim.truth.truth_json` so that tests and benches
can score what headd estimates (tests/headd/test_layout.py checks it).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from headd.drivers.model import AXIS_NAMES, HeadModel

# The tolerances of the table above, in the units of the fields.
FOCAL_SCALE = 0.027
ASPECT = 0.003
PRINCIPAL_POINT_PX = 15.0
K1 = (-0.35, 0.05)
K2 = (-0.05, 0.20)
TANGENTIAL = 0.002
MOUNT_DEG = 1.5
CENTRE_OFFSET_MM = 2.0
BASELINE_MM = 2.0
ZERO_OFFSET_DEG = 2.0
TILT_AXIS_MM = 3.0
PAN_AXIS_LEAN_DEG = 0.3
GAIN = 0.15
OFFSET_GREY = 10.0
GAMMA = (0.9, 1.1)
VIGNETTING = (0.05, 0.30)
NOISE_GREY = (1.0, 3.0)
EXPOSURE_S = (0.004, 0.012)
LATENCY_FRAMES = (1.0, 2.0)
MAX_DRAWS = 200                  # of a camera's distortion, until one is invertible


@dataclass(frozen=True)
class Photometry:
    """How a camera turns light into grey levels: ``grey = offset + 255 (gain v(r) I /
    255) ** gamma``, v(r) = 1 - vignetting (r / r_corner)^2 from the principal point."""

    gain: float = 1.0
    offset_grey: float = 0.0
    gamma: float = 1.0
    vignetting: float = 0.0

    @property
    def ideal(self) -> bool:
        return self == Photometry()


@dataclass(frozen=True)
class CameraTruth:
    """One camera as built. ``dist`` is OpenCV's (k1, k2, p1, p2, k3); ``mount_deg`` the
    camera's rotation on its vergence platform (roll about the optical axis, pitch about
    its x axis, yaw about its y axis); ``centre_offset_mm`` where its optical centre sits
    from where the model puts it (lateral, vertical, along the optical axis)."""

    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    mount_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    centre_offset_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    photometry: Photometry = field(default_factory=Photometry)
    noise_sigma: float = 0.0

    @property
    def distorted(self) -> bool:
        return any(self.dist)


@dataclass(frozen=True)
class UnitTruth:
    """A whole unit as built: both cameras, the head's geometry, its encoders' zeros and
    its cameras' timing. ``zero_offsets_deg`` (in ``AXIS_NAMES`` order): each axis's
    encoder reading at which it is truly at its zero, so that true = read - offset;
    ``tilt_axis_offset_mm``: the baseline (the vergence axes' line) above and in front of
    the tilt axis; ``pan_axis_lean_deg``: the pan axis leaning forward (its top towards
    +z) and to the right (towards +x)."""

    number: int
    width: int
    height: int
    left: CameraTruth
    right: CameraTruth
    baseline_mm: float
    zero_offsets_deg: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    tilt_axis_offset_mm: tuple[float, float] = (0.0, 0.0)
    pan_axis_lean_deg: tuple[float, float] = (0.0, 0.0)
    exposure_s: float = 0.0
    latency_frames: float = 0.0

    @property
    def ideal(self) -> bool:
        return self.number == 0

    def zero_offset(self, axis: str) -> float:
        return self.zero_offsets_deg[AXIS_NAMES.index(axis)]

    def camera(self, side: str) -> CameraTruth:
        return self.left if side == "left" else self.right


def ideal_camera(model: HeadModel) -> CameraTruth:
    cam = model.camera
    return CameraTruth(cam.focal_px, cam.focal_px, cam.cx, cam.cy)


def draw_unit(number: int, model: HeadModel) -> UnitTruth:
    """Unit ``number`` of this head model: 0 the ideal head, N >= 1 drawn from seed N."""
    if isinstance(number, bool) or not isinstance(number, int) or number < 0:
        raise ValueError(f"unit {number!r}: allowed is a whole number >= 0 (0: the ideal head)")
    cam = model.camera
    if number == 0:
        ideal = ideal_camera(model)
        return UnitTruth(0, cam.width, cam.height, ideal, ideal, model.geometry.baseline_mm)
    rng = np.random.default_rng(number)

    def sym(half: float, size: int | None = None) -> Any:
        return rng.uniform(-half, half, size)

    left, right = (_draw_camera(rng, model) for _ in range(2))
    return UnitTruth(
        number, cam.width, cam.height, left, right,
        baseline_mm=model.geometry.baseline_mm + float(sym(BASELINE_MM)),
        zero_offsets_deg=tuple(float(x) for x in sym(ZERO_OFFSET_DEG, 4)),  # type: ignore[arg-type]
        tilt_axis_offset_mm=tuple(float(x) for x in sym(TILT_AXIS_MM, 2)),  # type: ignore[arg-type]
        pan_axis_lean_deg=tuple(float(x) for x in sym(PAN_AXIS_LEAN_DEG, 2)),  # type: ignore[arg-type]
        exposure_s=float(rng.uniform(*EXPOSURE_S)),
        latency_frames=float(rng.uniform(*LATENCY_FRAMES)))


def _corner_radius(camera: CameraTruth, width: int, height: int) -> float:
    """The largest normalised (distorted) radius over the image."""
    xs = (np.array([0.0, width - 1.0]) - camera.cx) / camera.fx
    ys = (np.array([0.0, height - 1.0]) - camera.cy) / camera.fy
    return float(np.sqrt((xs[:, None] ** 2 + ys[None, :] ** 2).max()))


def distortion_problem(camera: CameraTruth, width: int, height: int) -> str | None:
    """Why this distortion cannot be drawn over the whole image (its radial mapping turns
    back before the corners), or None. Checked to 1.5 times the corners' radius, so that
    the undistorted field the inverse reaches is well inside the monotonic part."""
    k1, k2, _, _, k3 = camera.dist
    r = np.linspace(0.0, 1.5 * _corner_radius(camera, width, height), 400)
    r2 = r * r
    slope = 1.0 + 3.0 * k1 * r2 + 5.0 * k2 * r2 * r2 + 7.0 * k3 * r2 ** 3
    if (slope <= 0.2).any():
        return (f"the radial distortion (k1 {k1:.3f}, k2 {k2:.3f}) folds over at "
                f"r = {float(r[np.argmax(slope <= 0.2)]):.3f}, inside the image")
    return None


def _draw_camera(rng: np.random.Generator, model: HeadModel) -> CameraTruth:
    cam = model.camera
    fx = cam.focal_px * (1.0 + rng.uniform(-FOCAL_SCALE, FOCAL_SCALE))
    fy = fx * (1.0 + rng.uniform(-ASPECT, ASPECT))
    cx = cam.cx + rng.uniform(-PRINCIPAL_POINT_PX, PRINCIPAL_POINT_PX)
    cy = cam.cy + rng.uniform(-PRINCIPAL_POINT_PX, PRINCIPAL_POINT_PX)
    for _ in range(MAX_DRAWS):
        dist = (float(rng.uniform(*K1)), float(rng.uniform(*K2)),
                float(rng.uniform(-TANGENTIAL, TANGENTIAL)),
                float(rng.uniform(-TANGENTIAL, TANGENTIAL)), 0.0)
        truth = CameraTruth(float(fx), float(fy), float(cx), float(cy), dist)
        if distortion_problem(truth, cam.width, cam.height) is None:
            break
    else:
        raise ValueError(f"no invertible distortion in {MAX_DRAWS} draws for the "
                         f"{model.name} head's field")
    photometry = Photometry(gain=float(1.0 + rng.uniform(-GAIN, GAIN)),
                            offset_grey=float(rng.uniform(-OFFSET_GREY, OFFSET_GREY)),
                            gamma=float(rng.uniform(*GAMMA)),
                            vignetting=float(rng.uniform(*VIGNETTING)))
    return CameraTruth(
        truth.fx, truth.fy, truth.cx, truth.cy, truth.dist,
        mount_deg=tuple(float(x) for x in rng.uniform(-MOUNT_DEG, MOUNT_DEG, 3)),  # type: ignore[arg-type]
        centre_offset_mm=tuple(float(x) for x in  # type: ignore[arg-type]
                               rng.uniform(-CENTRE_OFFSET_MM, CENTRE_OFFSET_MM, 3)),
        photometry=photometry, noise_sigma=float(rng.uniform(*NOISE_GREY)))
