"""Each camera as ROS ``camera_info`` YAML, in the layout of ROS's camera_calibration_parsers
(``parse_yml.cpp`` of ros-perception/image_common): image_width, image_height,
camera_name, camera_matrix, distortion_model (plumb_bob), distortion_coefficients,
rectification_matrix and projection_matrix, each matrix as {rows, cols, data} row-major.

The rectification and projection matrices are the pair's, as ROS's stereo calibrator
writes them (``cv2.stereoRectify``, no black border kept): the right camera's projection
carries -fx' * baseline in its fourth column, so stereo_image_proc can use the pair.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from headd.calibration.errors import CalibrationError
from headd.calibration.solve import Calibration, CameraFit


def _matrix(name: str, a: np.ndarray) -> list[str]:
    rows, cols = a.shape
    data = ", ".join(f"{float(x):.8g}" for x in a.ravel())
    return [f"{name}:", f"  rows: {rows}", f"  cols: {cols}", f"  data: [{data}]"]


def camera_info_yaml(fit: CameraFit, name: str, size: tuple[int, int], R: np.ndarray,
                     P: np.ndarray) -> str:
    """One camera's file."""
    lines = [f"image_width: {size[0]}", f"image_height: {size[1]}", f"camera_name: {name}",
             *_matrix("camera_matrix", fit.K), "distortion_model: plumb_bob",
             *_matrix("distortion_coefficients", fit.dist.reshape(1, 5)),
             *_matrix("rectification_matrix", R), *_matrix("projection_matrix", P)]
    return "\n".join(lines) + "\n"


def write_camera_info(directory: str | Path, cal: Calibration) -> list[Path]:
    """``left.yaml`` and ``right.yaml`` in ``directory`` (made if missing); the paths."""
    s = cal.stereo
    R1, R2, P1, P2, *_ = cv2.stereoRectify(cal.left.K, cal.left.dist, cal.right.K,
                                           cal.right.dist, cal.image_size, s.R, s.T.reshape(3, 1),
                                           alpha=0)
    folder = Path(directory)
    written = []
    prefix = f"{cal.head}_" if cal.head else ""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        for side, fit, R, P in (("left", cal.left, R1, P1), ("right", cal.right, R2, P2)):
            path = folder / f"{side}.yaml"
            path.write_text(camera_info_yaml(fit, f"{prefix}{side}", cal.image_size, R, P))
            written.append(path)
    except OSError as err:
        raise CalibrationError(f"cannot write --camera-info {directory}: "
                               f"{err.strerror or err}") from None
    return written
