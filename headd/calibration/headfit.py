"""The head's kinematic calibration as a least-squares problem: from the board's corners
in each camera at each encoder reading, the :class:`~headd.drivers.kinematics.Kinematics`
whose predicted corners are nearest (``scipy.optimize.least_squares``).

The board stands at a known pose before the base (:func:`board_corners`): a view of an
unknown board could not tell a pan or tilt zero from a board turned about that axis.
The cameras' frames have been remapped to the model's nominal pinhole camera by the
camera calibration, so every prediction is the model's pinhole projection.

Each parameter's standard error is from the Jacobian at the solution and the residual
variance, sigma^2 (J^T J)^-1; a pose set whose Jacobian leaves a direction of the
parameters without effect is refused, naming the parameters of that direction.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from headd.calibration.board import Board
from headd.calibration.errors import CalibrationError
from headd.drivers.kinematics import CameraMount, Kinematics, camera_poses, project
from headd.drivers.model import AXIS_NAMES, HeadModel

BOARD_DISTANCE_MM = 1000.0
# A direction of the parameters whose singular value is below this fraction of the
# largest moves the corners by nothing a fit can measure: the pose set does not
# determine it.
OBSERVABLE = 1e-4
MAX_RESIDUAL_PX = 1.0             # a fit this far from its corners has not converged
# Nor has one whose residual is this many times the cameras' own (their calibration's
# RMS), however small: another unit's camera calibration fitted unit 1 to 0.47 px,
# against 0.044 px with its own (cameras' RMS 0.05 px).
RESIDUAL_OVER_CAMERAS = 4.0
MIN_RESIDUAL_LIMIT_PX = 0.25

# How far the fit may take each kind of parameter: beyond any head built to its drawings
# (zeros within 2 deg, mountings 1.5 deg, 3 mm); a fit that runs to one of them has
# explained the corners by something else than the head (a board elsewhere than said).
BOUND = {"deg": 8.0, "mm": 20.0}

# The parameter vector: (name, unit) in order.
PARAMETERS: tuple[tuple[str, str], ...] = (
    *((f"zero_{a}", "deg") for a in AXIS_NAMES),
    ("pan_lean_forward", "deg"), ("pan_lean_right", "deg"),
    *((f"{side}_{what}", unit) for side in ("left", "right")
      for what, unit in (("roll", "deg"), ("pitch", "deg"), ("pivot_right", "mm"),
                         ("pivot_up", "mm"), ("pivot_forward", "mm"),
                         ("centre_right", "mm"), ("centre_forward", "mm"))),
)


@dataclass(frozen=True)
class HeadView:
    """One pose: the encoder readings and the board's corners (N, 2) in each camera,
    in the nominal pinhole camera's pixels, in the order of :func:`board_corners`."""

    joints: dict[str, float]
    left: np.ndarray
    right: np.ndarray


def board_corners(board: Board, distance_mm: float = BOARD_DISTANCE_MM) -> np.ndarray:
    """The inner corners (N, 3) in the world of the board standing ``distance_mm``
    straight ahead of the base (centred on the pan axis at the tilt axis's height),
    facing it, upright, its rows along +x: the order :func:`~headd.calibration.board.
    detect` returns them in when the board is seen upright."""
    points = board.object_points().astype(float)
    points -= points.mean(axis=0)
    return np.column_stack([points[:, 0], -points[:, 1], np.full(len(points), distance_mm)])


def kinematics_of(x: np.ndarray) -> Kinematics:
    """The parameter vector as kinematics."""
    x = [float(v) for v in x]
    zeros = dict(zip(AXIS_NAMES, x[0:4], strict=True))
    left = CameraMount(x[6], x[7], (x[8], x[9], x[10]), (x[11], x[12]))
    right = CameraMount(x[13], x[14], (x[15], x[16], x[17]), (x[18], x[19]))
    return Kinematics(zeros, (x[4], x[5]), left, right)


def vector_of(k: Kinematics) -> np.ndarray:
    """The kinematics as a parameter vector (inverse of :func:`kinematics_of`)."""
    out = [k.zero_offsets_deg[a] for a in AXIS_NAMES] + list(k.pan_lean_deg)
    for m in (k.left, k.right):
        out += [m.roll_deg, m.pitch_deg, *m.pivot_mm, *m.centre_mm]
    return np.array(out, float)


def predict(model: HeadModel, k: Kinematics, joints: dict[str, float],
            world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where the nominal cameras of a head of kinematics ``k`` at readings ``joints`` see
    the world points."""
    cam = model.camera
    return tuple(project(pose, world, cam.focal_px, cam.cx, cam.cy)  # type: ignore[return-value]
                 for pose in camera_poses(model, joints, k))


@dataclass(frozen=True)
class PairPrior:
    """The cameras' relative pose the camera calibration measured (x_right = R x_left +
    T) at the encoder readings ``joints`` (the homed pose its views were taken in): at
    0.5-1 m from many boards it knows the optical centres' distance to about 0.1 mm,
    which views of one board at 1.5 m do not (measured on units 1-3: 0.05-0.09 mm)."""

    R: np.ndarray
    T: np.ndarray
    joints: dict[str, float]


# The pair's prior in pixels of residual: a 0.1 mm or 0.01 deg difference weighs as much
# as one corner's typical residual (0.08 px).
PRIOR_PX_PER_MM = 0.8
PRIOR_PX_PER_DEG = 8.0


def pair_residual(model: HeadModel, k: Kinematics, prior: PairPrior) -> np.ndarray:
    import cv2

    left, right = camera_poses(model, prior.joints, k)
    R = right.rotation @ left.rotation.T
    T = right.rotation @ (left.centre - right.centre)
    turn = cv2.Rodrigues(R @ prior.R.T)[0].ravel()
    return np.concatenate([(T - prior.T) * PRIOR_PX_PER_MM,
                           np.degrees(turn) * PRIOR_PX_PER_DEG])


def residuals(x: np.ndarray, model: HeadModel, views: Sequence[HeadView],
              world: np.ndarray, prior: PairPrior | None = None) -> np.ndarray:
    k = kinematics_of(x)
    out = []
    for view in views:
        left, right = predict(model, k, view.joints, world)
        out += [(left - view.left).ravel(), (right - view.right).ravel()]
    if prior is not None:
        out.append(pair_residual(model, k, prior))
    return np.concatenate(out)


@dataclass(frozen=True)
class HeadFit:
    kinematics: Kinematics
    residual_px: float               # RMS over all corners of both cameras
    std_errors: dict[str, float]     # per PARAMETERS name, in its unit
    baseline_mm: float               # between the optical centres, at parallel axes
    baseline_std_mm: float
    views: int
    evaluations: int
    board_distance_mm: float = BOARD_DISTANCE_MM
    date: str = ""

    def summary(self) -> dict[str, Any]:
        """The JSON ``headd calibrate head`` prints (docs/calibration.md)."""
        k = self.kinematics
        std = self.std_errors
        return {
            "zero_offsets_deg": {a: float(k.zero_offsets_deg[a]) for a in AXIS_NAMES},
            "baseline_mm": self.baseline_mm,
            "residual_px": self.residual_px,
            "std_errors": {**{f"zero_offsets_deg.{a}": std[f"zero_{a}"] for a in AXIS_NAMES},
                           "baseline_mm": self.baseline_std_mm,
                           **{name: std[name] for name, _ in PARAMETERS[4:]}},
            "pan_lean_deg": {"forward": k.pan_lean_deg[0], "right": k.pan_lean_deg[1]},
            **{side: {"roll_deg": m.roll_deg, "pitch_deg": m.pitch_deg,
                      "pivot_mm": dict(zip(("right", "up", "forward"), m.pivot_mm,
                                           strict=True)),
                      "centre_mm": dict(zip(("right", "forward"), m.centre_mm, strict=True))}
               for side, m in (("left", k.left), ("right", k.right))},
            "views": self.views, "board_distance_mm": self.board_distance_mm,
            "evaluations": self.evaluations,
        }


def unobservable(jacobian: np.ndarray) -> list[str]:
    """The parameters of the directions the Jacobian leaves without effect (empty when
    every parameter is determined)."""
    scale = np.linalg.norm(jacobian, axis=0)
    if (scale == 0).any():
        return [PARAMETERS[i][0] for i in np.flatnonzero(scale == 0)]
    _, s, vt = np.linalg.svd(jacobian / scale, full_matrices=False)
    names: list[str] = []
    for value, direction in zip(s, vt, strict=True):
        if value < OBSERVABLE * s[0]:
            for i in np.flatnonzero(np.abs(direction) > 0.3):
                if PARAMETERS[i][0] not in names:
                    names.append(PARAMETERS[i][0])
    return names


def optical_baseline(model: HeadModel, k: Kinematics) -> float:
    """The distance between the optical centres with the optical axes parallel."""
    left, right = camera_poses(model, k.zero_offsets_deg, k)
    return float(np.linalg.norm(right.centre - left.centre))


def fit_head(model: HeadModel, views: Sequence[HeadView], board: Board,
             distance_mm: float = BOARD_DISTANCE_MM,
             prior: PairPrior | None = None, camera_rms_px: float | None = None) -> HeadFit:
    """The kinematics of the head that saw ``views`` of the board at ``world``;
    ``camera_rms_px``: the cameras' calibration RMS, which the fit's residual must stay
    near."""
    from scipy.optimize import least_squares  # noqa: F401 (its BLAS loaded, to be limited)
    from threadpoolctl import threadpool_limits

    # On one BLAS thread: OpenBLAS's own threads made each SVD of the fit's tall, narrow
    # Jacobian (5,210 x 20) 30 times slower (57 ms of CPU against 2 ms; 2.2 s of the 9 s
    # of `headd calibrate head --unit 1`, more on a busy machine).
    with threadpool_limits(limits=1, user_api="blas"):
        return _fit_head(model, views, board, distance_mm, prior, camera_rms_px)


def _fit_head(model: HeadModel, views: Sequence[HeadView], board: Board, distance_mm: float,
              prior: PairPrior | None, camera_rms_px: float | None) -> HeadFit:
    from scipy.optimize import least_squares

    world = board_corners(board, distance_mm)
    x0 = np.zeros(len(PARAMETERS))
    bound = np.array([BOUND[unit] for _, unit in PARAMETERS])
    result = least_squares(residuals, x0, args=(model, views, world, prior), method="trf",
                           bounds=(-bound, bound), x_scale="jac", xtol=1e-12, ftol=1e-12,
                           max_nfev=200)
    r = result.fun
    corners = r[:len(r) - (6 if prior is not None else 0)]
    rms = float(np.sqrt(np.mean(corners ** 2) * 2))   # per corner: both coordinates
    limit = MAX_RESIDUAL_PX if camera_rms_px is None else min(
        MAX_RESIDUAL_PX, max(MIN_RESIDUAL_LIMIT_PX, RESIDUAL_OVER_CAMERAS * camera_rms_px))
    if result.status <= 0 or not np.isfinite(rms) or rms > limit:
        raise CalibrationError(
            f"the head's fit did not converge (residual {rms:.2f} px after "
            f"{result.nfev} evaluations): check that the board stands where "
            f"--board-distance says, square to the base, and that the cameras' "
            f"calibration is of this head")
    at_bound = [PARAMETERS[i][0] for i in np.flatnonzero(np.abs(result.x) > 0.999 * bound)]
    if at_bound:
        raise CalibrationError(
            f"the head's fit did not converge: it ran {', '.join(at_bound)} to its bound "
            f"(residual {rms:.2f} px): check that the board stands where --board-distance "
            f"says, straight ahead of the base, facing it, and that the cameras' "
            f"calibration is of this head")
    J = result.jac
    missing = unobservable(J)
    if missing:
        raise CalibrationError(
            f"the poses leave {', '.join(missing)} unobservable: add poses that move "
            f"every axis (pan, tilt and each vergence) on its own")
    dof = max(1, len(r) - len(x0))
    cov = np.linalg.inv(J.T @ J) * float(r @ r) / dof
    std = np.sqrt(np.diag(cov))
    k = kinematics_of(result.x)
    # The baseline's error through its gradient in the parameters.
    b = optical_baseline(model, k)
    grad = np.zeros(len(x0))
    for i in range(len(x0)):
        step = np.zeros(len(x0))
        step[i] = 1e-4
        grad[i] = (optical_baseline(model, kinematics_of(result.x + step)) - b) / 1e-4
    return HeadFit(k, rms, {name: float(s) for (name, _), s in zip(PARAMETERS, std, strict=True)},
                   b, float(np.sqrt(grad @ cov @ grad)), len(views), int(result.nfev),
                   distance_mm)
