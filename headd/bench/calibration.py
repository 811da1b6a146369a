"""``headd bench calibration``: what calibrated cameras cost per pair — the precomputed
remap of both frames to the nominal pinhole camera, beside the plain grab of the
simulated lab in the same run, and beside the alternative of undistorting only what is
needed (a centre patch, a point)."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from headd.bench.common import interleaved_ms, machine, median_ms

# A 6-8 mm lens on the Kiel head's sensor: focal lengths 2 % apart, the principal point
# off by 12 px, barrel distortion (the cost does not depend on the values).
_K = np.array([[690.0, 0, 268.0], [0, 704.0, 231.0], [0, 0, 1]])
_DIST = np.array([-0.28, 0.09, 0.0012, -0.0008, 0.0])
PATCH = 128                   # the finest levels' centre window, generously


def bench_calibration(args: argparse.Namespace) -> dict[str, Any]:
    """ms per pair: the plain and the calibrated grab of the simulated lab, the remap of
    a pair (as the calibrated camera does, and with fixed-point maps), a centre
    patch's remap and one point's undistortion (the "only where needed" alternative)."""
    import cv2

    from headd.calibration.board import Board
    from headd.calibration.camera import MAP_TYPE, CalibratedStereoCamera, nominal_matrix
    from headd.calibration.solve import Calibration, CameraFit, StereoFit
    from headd.simrig import SimRig

    n = args.repeats
    with SimRig.build("lab", unit=args.unit) as rig:
        cam = rig.model.camera
        fit = CameraFit(_K, _DIST, 0.0, 0)
        cal = Calibration((cam.width, cam.height), Board(9, 6, 25.0), fit, fit,
                          StereoFit(np.eye(3), np.zeros(3), 0.0, 0), 0)
        calibrated = CalibratedStereoCamera(rig.cameras, cal, cam)
        grabs = interleaved_ms({"grab_ms": rig.cameras.grab,
                                "calibrated_grab_ms": calibrated.grab}, n)
        frame = rig.cameras.grab()
    size = (cam.width, cam.height)
    K = nominal_matrix(cam)
    fixed_maps = cv2.initUndistortRectifyMap(_K, _DIST, None, K, size, cv2.CV_16SC2)
    x0, y0 = (cam.width - PATCH) // 2, (cam.height - PATCH) // 2
    patch_maps = [m[y0:y0 + PATCH, x0:x0 + PATCH] for m in calibrated._tables[0]]
    point = np.array([[[cam.cx, cam.cy]]])
    remaps = interleaved_ms({
        "remap_pair_ms": lambda: (calibrated.remap(frame.left, 0),
                                  calibrated.remap(frame.right, 1)),
        "remap_pair_fixed_point_maps_ms": lambda: [cv2.remap(im, *fixed_maps,
                                                             cv2.INTER_LINEAR)
                                                   for im in (frame.left, frame.right)],
        "remap_centre_patch_pair_ms": lambda: [cv2.remap(im, *patch_maps, cv2.INTER_LINEAR)
                                               for im in (frame.left, frame.right)],
        "undistort_point_ms": lambda: cv2.undistortPoints(point, _K, _DIST, P=K),
    }, n)
    init_ms = median_ms(lambda: cv2.initUndistortRectifyMap(_K, _DIST, None, K, size,
                                                            MAP_TYPE), max(3, n // 10))
    return {"bench": "calibration", "machine": machine(), "unit": args.unit, "repeats": n,
            "image": list(size),
            "frame_period_ms_at_25fps": 40.0, **grabs, **remaps, "patch_px": PATCH,
            "map_init_ms": init_ms}
