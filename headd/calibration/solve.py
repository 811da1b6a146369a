"""From views of the board to a calibration: each camera's intrinsics and distortion
(``cv2.calibrateCamera``), then the stereo extrinsics at the pose the views were taken in
(``cv2.stereoCalibrate``, the intrinsics held at the per-camera fits).

Each camera is fitted on every view in which it saw the whole board, the pair on the
views in which both did: a board near one image's edge is often out of the other's, and
those are the views that pin the distortion down.

Why the intrinsics are held in the stereo fit: on OpenCV's sample pairs, refining them
there (``CALIB_USE_INTRINSIC_GUESS``) lowers the stereo RMS by 0.001 px and predicts a
left-out pair no better (see docs/calibration.md for the figures), and it lets the pair's
fit move a camera's intrinsics away from the single-camera fit that saw more views.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from headd.calibration.board import Board
from headd.calibration.errors import CalibrationError

MIN_VIEWS = 3                    # per camera, and pairs: fewer do not fix the intrinsics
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

    def to_json(self) -> dict:
        K = self.K
        return {"rms_px": round(self.rms_px, 4), "fx": float(K[0, 0]), "fy": float(K[1, 1]),
                "cx": float(K[0, 2]), "cy": float(K[1, 2]),
                "dist": [float(x) for x in self.dist], "views": self.views,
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
    and ``model`` name the head it was made for, ``date`` when (ISO 8601, UTC)."""

    image_size: tuple[int, int]
    board: Board
    left: CameraFit
    right: CameraFit
    stereo: StereoFit
    views: int                       # pairs grabbed
    head: str = ""
    model: str = ""
    date: str = ""

    def summary(self) -> dict:
        """The JSON summary ``headd calibrate cameras`` prints."""
        return {"left": self.left.to_json(), "right": self.right.to_json(),
                "stereo": self.stereo.to_json(), "views": self.views,
                "image_size": list(self.image_size), "board": self.board.describe()}


def fit_camera(corners: Sequence[tuple[str, np.ndarray]], board: Board,
               image_size: tuple[int, int]) -> CameraFit:
    """One camera's intrinsics and distortion from its (view name, corners) pairs."""
    objects = [board.object_points()] * len(corners)
    points = [c.reshape(-1, 1, 2).astype(np.float32) for _, c in corners]
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(objects, points, image_size, None, None,
                                                     criteria=_CRITERIA)
    per_view = {}
    for (name, c), r, t in zip(corners, rvecs, tvecs, strict=True):
        projected, _ = cv2.projectPoints(board.object_points(), r, t, K, dist)
        per_view[name] = float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - c) ** 2,
                                                      axis=1))))
    return CameraFit(K, dist.ravel()[:5].copy(), float(rms), len(corners), per_view)


def fit_stereo(pairs: Sequence[View], board: Board, image_size: tuple[int, int],
               left: CameraFit, right: CameraFit) -> StereoFit:
    """The pair's extrinsics from the views both cameras saw, intrinsics held."""
    objects = [board.object_points()] * len(pairs)
    lp = [v.left.reshape(-1, 1, 2).astype(np.float32) for v in pairs]    # type: ignore
    rp = [v.right.reshape(-1, 1, 2).astype(np.float32) for v in pairs]   # type: ignore
    result = cv2.stereoCalibrate(objects, lp, rp, left.K, left.dist, right.K, right.dist,
                                 image_size, flags=cv2.CALIB_FIX_INTRINSIC,
                                 criteria=_CRITERIA)
    rms, R, T = result[0], result[5], result[6]
    return StereoFit(R, T.reshape(3), float(rms), len(pairs))


def calibrate(views: Sequence[View], board: Board, image_size: tuple[int, int]) -> Calibration:
    """Both cameras and the pair; a CalibrationError when too few views saw the board."""
    lefts = [(v.name, v.left) for v in views if v.left is not None]
    rights = [(v.name, v.right) for v in views if v.right is not None]
    pairs = [v for v in views if v.both]
    for what, found in (("the left camera", lefts), ("the right camera", rights),
                        ("both cameras", pairs)):
        if len(found) < MIN_VIEWS:
            raise CalibrationError(f"board of {board.describe()} found in {len(found)} of "
                                   f"{len(views)} views by {what}: need at least {MIN_VIEWS}")
    left = fit_camera(lefts, board, image_size)           # type: ignore[arg-type]
    right = fit_camera(rights, board, image_size)         # type: ignore[arg-type]
    stereo = fit_stereo(pairs, board, image_size, left, right)
    return Calibration(image_size, board, left, right, stereo, len(views))
