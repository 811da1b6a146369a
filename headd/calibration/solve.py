"""From views of the board to a calibration: each camera's intrinsics and distortion
(``cv2.calibrateCamera``), then the stereo extrinsics at the pose the views were taken in
(``cv2.stereoCalibrate``, the intrinsics held from the per-camera fits).

Each camera is fitted on every view in which it saw the whole board, the pair on the
views in which both did: a board near one image's edge is often out of the other's, and
those are the views that pin the distortion down.

Held (``CALIB_FIX_INTRINSIC``), not refined, in the pair's fit: the pair's views are the
few near the middle that both cameras see, and refining the intrinsics on them trades
the truth of the intrinsics for the fit of those views. Measured on simulated units 1-3
(boards 0.4 of the width; ``left_out_error_px``, and scoring against ``headd sim truth``):
refining lowered the
stereo RMS by 0.001-0.003 px and the error of predicting a left-out pair by 0.004-0.028 px, but
moved principal points up to 1.50 px from the truth (held: 1.15 px) and corner pixels'
distortion up to 0.93 px (held: 0.35 px). On OpenCV's sample pairs the two differ by
0.0013 px of stereo RMS. The next step (the head's kinematic calibration) re-measures
the cameras' relative pose from many poses anyway.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import cv2
import numpy as np

from headd.calibration.board import Board
from headd.calibration.errors import CalibrationError

MIN_VIEWS = 3                    # per camera, and pairs: fewer do not fix the intrinsics
MAX_RMS_PX = 3.0                 # a fit this far from its corners has failed
# k3 is fitted only where it lowers a camera's RMS by more than this fraction. Over the
# views a board can cover, k2 and k3 trade against each other and a free k3 extrapolates
# into the image's corners: on simulated units whose lenses have no sixth-order term
# (k1 -0.31..0.04), a free k3 moved corner pixels up to 2.5 px from the truth, a held one
# 0.4 px, at the same RMS (0.046 against 0.046 px); on OpenCV's sample pairs (k1 -0.29)
# holding it costs 0.0001 px (left) and 0.0007 px (right). A wide lens that needs k3
# lowers the RMS by far more than this.
K3_GAIN = 0.05
_CRITERIA = (cv2.TERM_CRITERIA_MAX_ITER + cv2.TERM_CRITERIA_EPS, 100, 1e-6)


@dataclass(frozen=True)
class View:
    """One grab of the pair: the board's corners (N, 2) in each image, or None where that
    camera did not see the whole board."""

    name: str
    left: np.ndarray | None
    right: np.ndarray | None

    @property
    def both(self) -> bool:
        return self.left is not None and self.right is not None


@dataclass(frozen=True)
class CameraFit:
    """One camera: K (3x3), dist (k1, k2, p1, p2, k3), reprojection RMS over its views."""

    K: np.ndarray
    dist: np.ndarray
    rms_px: float
    views: int
    view_rms_px: dict[str, float] = field(default_factory=dict)
    k3_fitted: bool = False          # else held at 0 (see K3_GAIN)
    # The standard errors of fx, fy, cx, cy (px) from the fit's Jacobian and residuals:
    # how well the views pin each down (NaN where unknown, as for a file's fits).
    std_px: tuple[float, float, float, float] = (math.nan,) * 4

    def to_json(self) -> dict:
        K = self.K
        return {"rms_px": round(self.rms_px, 4), "fx": float(K[0, 0]), "fy": float(K[1, 1]),
                "cx": float(K[0, 2]), "cy": float(K[1, 2]),
                "dist": [float(x) for x in self.dist], "k3_fitted": self.k3_fitted,
                "std_errors_px": {k: (round(v, 4) if math.isfinite(v) else None)
                                  for k, v in zip(("fx", "fy", "cx", "cy"), self.std_px,
                                                  strict=True)},
                "views": self.views,
                "view_rms_px": {k: round(v, 4) for k, v in self.view_rms_px.items()}}


@dataclass(frozen=True)
class StereoFit:
    """The right camera's pose in the left camera's frame: x_right = R x_left + T (mm)."""

    R: np.ndarray
    T: np.ndarray
    rms_px: float
    views: int

    @property
    def baseline_mm(self) -> float:
        return float(np.linalg.norm(self.T))

    @property
    def rotation_deg(self) -> list[float]:
        """R as a rotation vector (axis times angle), in degrees."""
        vector, _ = cv2.Rodrigues(self.R)
        return [math.degrees(float(x)) for x in vector.ravel()]

    def to_json(self) -> dict:
        return {"rms_px": round(self.rms_px, 4), "baseline_mm": self.baseline_mm,
                "rotation_deg": self.rotation_deg, "views": self.views,
                "T_mm": [float(x) for x in self.T.ravel()]}


@dataclass(frozen=True)
class Calibration:
    """Both cameras and the pair, for images of ``image_size`` (width, height); ``head``
    and ``model`` name the head it was made for, ``cameras`` the cameras it was made on
    (e.g. "simulated unit 1"; "" where unknown: saved images, or a file from before it
    was recorded), ``date`` when (ISO 8601, UTC)."""

    image_size: tuple[int, int]
    board: Board
    left: CameraFit
    right: CameraFit
    stereo: StereoFit
    views: int                       # pairs grabbed
    head: str = ""
    model: str = ""
    date: str = ""
    kinematics: Any = None           # a HeadFit of headd calibrate head, or None
    cameras: str = ""

    def summary(self) -> dict:
        """The JSON summary ``headd calibrate cameras`` prints."""
        return {"left": self.left.to_json(), "right": self.right.to_json(),
                "stereo": self.stereo.to_json(), "views": self.views,
                "image_size": list(self.image_size), "board": self.board.describe()}


def reprojection(corners: Sequence[tuple[str, np.ndarray]], board: Board, K: np.ndarray,
                 dist: np.ndarray) -> tuple[float, dict[str, float]]:
    """The RMS reprojection error of a camera model over its views (the board placed in
    each by its corners, ``cv2.solvePnP``), and each view's own."""
    objects = board.object_points()
    squares, per_view = [], {}
    for name, c in corners:
        _, rvec, tvec = cv2.solvePnP(objects, c, K, dist)
        rvec, tvec = cv2.solvePnPRefineLM(objects, c, K, dist, rvec, tvec)
        projected, _ = cv2.projectPoints(objects, rvec, tvec, K, dist)
        d2 = np.sum((projected.reshape(-1, 2) - c) ** 2, axis=1)
        squares.append(d2)
        per_view[name] = float(np.sqrt(d2.mean()))
    return float(np.sqrt(np.concatenate(squares).mean())), per_view


def fit_camera(corners: Sequence[tuple[str, np.ndarray]], board: Board,
               image_size: tuple[int, int]) -> CameraFit:
    """One camera's intrinsics and distortion from its (view name, corners) pairs: k3
    held at 0 unless fitting it lowers the RMS by more than :data:`K3_GAIN`."""
    objects = [board.object_points()] * len(corners)
    points = [c.reshape(-1, 1, 2).astype(np.float32) for _, c in corners]
    fits = []
    for flags in (cv2.CALIB_FIX_K3, 0):
        rms, K, dist, _, _, std, _, _ = cv2.calibrateCameraExtended(
            objects, points, image_size, None, None, flags=flags, criteria=_CRITERIA)
        fits.append((rms, K, dist.ravel()[:5].copy(), std.ravel()[:4].copy()))
    held, free = fits
    k3_fitted = free[0] < (1.0 - K3_GAIN) * held[0]
    _, K, dist, std = free if k3_fitted else held
    rms, per_view = reprojection(corners, board, K, dist)
    return CameraFit(K, dist, rms, len(corners), per_view, k3_fitted=k3_fitted,
                     std_px=tuple(float(x) for x in std))  # type: ignore[arg-type]


def fit_stereo(pairs: Sequence[View], board: Board, image_size: tuple[int, int],
               left: CameraFit, right: CameraFit, *, refine: bool = True
               ) -> tuple[StereoFit, tuple[np.ndarray, ...]]:
    """The pair's extrinsics from the views both cameras saw, the intrinsics refined
    from the per-camera fits (or, not ``refine``, held); and the intrinsics after it,
    (K left, dist left, K right, dist right)."""
    objects = [board.object_points()] * len(pairs)
    lp = [v.left.reshape(-1, 1, 2).astype(np.float32) for v in pairs]    # type: ignore
    rp = [v.right.reshape(-1, 1, 2).astype(np.float32) for v in pairs]   # type: ignore
    flags = cv2.CALIB_USE_INTRINSIC_GUESS if refine else cv2.CALIB_FIX_INTRINSIC
    if refine and not (left.k3_fitted and right.k3_fitted):
        flags |= cv2.CALIB_FIX_K3        # held where either camera's own fit held it
    result = cv2.stereoCalibrate(objects, lp, rp, left.K.copy(), left.dist.copy(),
                                 right.K.copy(), right.dist.copy(), image_size, flags=flags,
                                 criteria=_CRITERIA)
    rms, Kl, dl, Kr, dr, R, T = result[:7]
    return StereoFit(R, T.reshape(3), float(rms), len(pairs)), (Kl, dl, Kr, dr)


def refit(fit: CameraFit, corners: Sequence[tuple[str, np.ndarray]], board: Board,
          K: np.ndarray, dist: np.ndarray) -> CameraFit:
    """``fit`` with the intrinsics the pair's fit refined, and its errors over all the
    camera's views again."""
    dist = dist.ravel()[:5].copy()
    rms, per_view = reprojection(corners, board, K, dist)
    return replace(fit, K=K, dist=dist, rms_px=rms, view_rms_px=per_view)


def calibrate(views: Sequence[View], board: Board, image_size: tuple[int, int], *,
              refine: bool = False) -> Calibration:
    """Both cameras and the pair (``refine``: the intrinsics refined in the pair's fit,
    else held); a CalibrationError when too few views saw the board."""
    lefts = [(v.name, v.left) for v in views if v.left is not None]
    rights = [(v.name, v.right) for v in views if v.right is not None]
    pairs = [v for v in views if v.both]
    for what, found in (("the left camera", lefts), ("the right camera", rights),
                        ("both cameras", pairs)):
        if len(found) < MIN_VIEWS:
            raise CalibrationError(f"board of {board.describe()} found in {len(found)} of "
                                   f"{len(views)} views by {what}: need at least {MIN_VIEWS}")
    try:
        left = fit_camera(lefts, board, image_size)       # type: ignore[arg-type]
        right = fit_camera(rights, board, image_size)     # type: ignore[arg-type]
        stereo, (Kl, dl, Kr, dr) = fit_stereo(pairs, board, image_size, left, right,
                                              refine=refine)
        if refine:
            left = refit(left, lefts, board, Kl, dl)      # type: ignore[arg-type]
            right = refit(right, rights, board, Kr, dr)   # type: ignore[arg-type]
    except cv2.error as err:
        raise CalibrationError(f"the fit failed ({err.err}): the views do not determine "
                               "the cameras; tilt the board and move it about") from None
    for what, rms in (("the left camera", left.rms_px), ("the right camera", right.rms_px),
                      ("the pair", stereo.rms_px)):
        if not rms <= MAX_RMS_PX:
            # Views all alike (a board straight on, in one place) leave the focal length
            # and the distance undetermined: the fit runs off, without an error.
            raise CalibrationError(f"the fit of {what} failed (RMS {rms:.3g} px): the "
                                   "views do not determine the cameras; tilt the board and "
                                   "move it about")
    return Calibration(image_size, board, left, right, stereo, len(views))


def left_out_error_px(views: Sequence[View], board: Board, image_size: tuple[int, int], *,
                      refine: bool = False) -> float:
    """How well a calibration predicts a pair it was not made from: for each pair, the
    calibration of the other views places the board by its left corners and projects it
    into the right image; the RMS over all of them of the distance to the right corners."""
    errors = []
    for k, view in enumerate(views):
        if not view.both:
            continue
        cal = calibrate([v for i, v in enumerate(views) if i != k], board, image_size,
                        refine=refine)
        objects = board.object_points()
        _, rvec, tvec = cv2.solvePnP(objects, view.left, cal.left.K, cal.left.dist)
        R_left, _ = cv2.Rodrigues(rvec)
        in_right = (cal.stereo.R @ (R_left @ objects.T + tvec)).T + cal.stereo.T
        uv, _ = cv2.projectPoints(in_right, np.zeros(3), np.zeros(3), cal.right.K,
                                  cal.right.dist)
        errors.append(np.sum((uv.reshape(-1, 2) - view.right) ** 2, axis=1))
    return float(np.sqrt(np.mean(np.concatenate(errors))))
