"""A calibrated stereo camera: any :class:`StereoCamera` whose frames are remapped to the
head model's nominal virtual pinhole camera — its focal length, the principal point at
the image centre, no distortion — which is what the rest of headd assumes.

So a fixation that centres a point in the remapped image has it on the ray through the
camera's calibrated principal point, and every projection headd makes with the nominal
model is one through the camera's own intrinsics and distortion. Each camera keeps its
own rotation (no stereo rectification): the head verges, and its kinematics are
calibrated apart (the next step).

The remap is precomputed (``cv2.initUndistortRectifyMap``) and costs about a millisecond
a pair at 512x480 (``headd bench calibration``: 0.8-1.0 ms beside a plain simulated grab
of 9-11 ms; 2.5 % of a frame period at 25 fps). Undistorting only what is needed costs
less (a 128 px centre patch 0.1 ms, one point 0.02 ms), but the disparity measurement
reads every level of a pyramid of the whole image and the gaze search the periphery:
each would need its own undistortion, and every projection its distortion model. One
remap where the frames enter keeps all of them unchanged.

Float maps (``CV_32FC1``), not fixed-point ones (``CV_16SC2``): with OpenCV 5.1 here the
float maps remap a pair faster (0.76 against 0.97 ms, 0.93 against 1.25 ms, in turn in
the same runs), and sample exactly rather than to 1/32 px.
"""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import Any

import cv2
import numpy as np

from headd.calibration.file import check_fits, read_calibration
from headd.calibration.solve import Calibration, CameraFit
from headd.drivers.interface import StereoCamera, StereoFrame, WrappedStereoCamera
from headd.drivers.kinematics import CameraMount, rot_x_up, rot_z
from headd.drivers.model import CameraSpec

log = logging.getLogger(__name__)


def nominal_matrix(camera: CameraSpec) -> np.ndarray:
    """The head model's pinhole camera: K of its focal length and image centre."""
    f = camera.focal_px
    return np.array([[f, 0.0, camera.cx], [0.0, f, camera.cy], [0.0, 0.0, 1.0]])


MAP_TYPE = cv2.CV_32FC1       # see above: faster here than CV_16SC2, and exact


_FLIP_Y = np.diag([1.0, -1.0, 1.0])


def rectifying_rotation(mount: CameraMount) -> np.ndarray:
    """From the camera's frame to the nominal one on its vergence platform: undoes the
    mounting roll and pitch the head's calibration measured (x_nominal = R x_camera)."""
    m = rot_x_up(mount.pitch_deg) @ rot_z(mount.roll_deg)
    return _FLIP_Y @ m @ _FLIP_Y


def remap_tables(fit: CameraFit, camera: CameraSpec,
                 rotation: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """For each pixel of the nominal camera, where to sample the real camera's image;
    turned by ``rotation`` (the homography K R K^-1 folded into the same map)."""
    return cv2.initUndistortRectifyMap(fit.K, fit.dist, rotation, nominal_matrix(camera),
                                       (camera.width, camera.height), MAP_TYPE)


class CalibratedStereoCamera(WrappedStereoCamera):
    """``raw``'s pairs as the nominal pinhole cameras of ``camera`` would see them."""

    def __init__(self, raw: StereoCamera, calibration: Calibration, camera: CameraSpec,
                 source: str = "") -> None:
        super().__init__(raw)
        self.calibration = calibration
        self.source = source
        head = calibration.kinematics
        mounts = ((head.kinematics.left, head.kinematics.right) if head is not None
                  else (None, None))
        self._rotations = [None if mount is None else rectifying_rotation(mount)
                           for mount in mounts]
        self._camera = camera
        self._tables = [remap_tables(fit, camera, rotation) for fit, rotation in
                        zip((calibration.left, calibration.right), self._rotations,
                            strict=True)]
        if hasattr(raw, "truth"):
            # A simulator's scoring hook (never a real camera's): the truth of the point a
            # fixation centres, which is the raw pixel the remapped centre comes from.
            self.truth = self._truth_at_centre
        if hasattr(raw, "render"):
            # A simulator's noise-free pair (the experiments' cues), remapped as a grab is.
            self.render = self._render_remapped

    def raw_pixel(self, side: int, x: float, y: float) -> tuple[float, float]:
        """Where the nominal pixel (x, y) of camera ``side`` (0: left, 1: right) lies in
        the raw image: what the remap samples there (OpenCV's model, inverted)."""
        fit = (self.calibration.left, self.calibration.right)[side]
        ray = np.linalg.solve(nominal_matrix(self._camera), np.array([x, y, 1.0]))
        rotation = self._rotations[side]
        if rotation is not None:
            ray = rotation.T @ ray
        pixel, _ = cv2.projectPoints(ray.reshape(1, 1, 3), np.zeros(3), np.zeros(3),
                                     fit.K, fit.dist)
        return float(pixel[0, 0, 0]), float(pixel[0, 0, 1])

    def _render_remapped(self, joints: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
        left, right = self.raw.render(joints)
        return self.remap(left, 0), self.remap(right, 1)

    def _truth_at_centre(self, joints: dict[str, float]) -> float | None:
        centre = self.raw_pixel(1, self._camera.cx, self._camera.cy)
        return self.raw.truth(joints, pixel=centre)

    def remap(self, image: np.ndarray, side: int) -> np.ndarray:
        """One raw image (0: left, 1: right) as the nominal camera sees it."""
        map1, map2 = self._tables[side]
        return cv2.remap(image, map1, map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def grab(self) -> StereoFrame:
        frame = self.raw.grab()
        return replace(frame, left=self.remap(frame.left, 0), right=self.remap(frame.right, 1))


def load_calibration(path: str, head: str, model: str, size: tuple[int, int]) -> Calibration:
    """The calibration file ``path``, checked to be of this head, head model and image
    size (a CalibrationError naming the difference)."""
    cal = read_calibration(path)
    check_fits(cal, path, head, model, size)
    return cal


def calibrated(raw: StereoCamera, config: Any) -> StereoCamera:
    """``raw`` calibrated by the config's calibration file, or ``raw`` itself without
    one (the nominal model: :func:`uncalibrated_note`)."""
    path = config.calibration.file
    if not path:
        return raw
    camera = config.model.camera
    cal = load_calibration(path, config.head.name, config.model.name,
                           (camera.width, camera.height))
    log.info("camera calibration loaded from %s (made %s, %d views%s)", path,
             cal.date or "on an unknown date", cal.views,
             ", with the head's kinematics" if cal.kinematics is not None else "")
    return CalibratedStereoCamera(raw, cal, camera, path)


def uncalibrated_note(config: Any) -> str | None:
    """What ``headd run`` says at start when its cameras have no calibration; else None."""
    if config.cameras.backend == "none" or config.calibration.file:
        return None
    camera = config.model.camera
    return (f"no camera calibration (calibration.file): the cameras are taken to be the "
            f"nominal pinhole camera of head model {config.model.name!r} "
            f"({camera.width}x{camera.height}, f = {camera.focal_px:.1f} px)")


def calibration_status(cameras: StereoCamera | None) -> dict[str, Any] | None:
    """The calibration ``cameras`` are remapped by (through any wrapper around them), as
    ``status`` shows it (docs/messages.md); None when they have none (or there are none)."""
    calibration = getattr(cameras, "calibration", None)
    if calibration is None:
        return None
    return {"file": getattr(cameras, "source", None), "head": calibration.head,
            "model": calibration.model, "cameras": calibration.cameras or None,
            "date": calibration.date,
            "image_size": list(calibration.image_size),
            "kinematics": calibration.kinematics is not None}
