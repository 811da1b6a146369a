"""Where a unit's cameras truly are, at the true joint angles: the model's kinematics
(``headd.drivers.kinematics``) with the unit's true baseline, the vergence axes' line
offset from the tilt axis, the pan axis's lean, and each camera's mounting rotation and
optical-centre offset on its vergence platform. Unit 0 is the model itself.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from headd.drivers.kinematics import CameraPose, camera_poses, rot_x_up, rot_y, rot_z
from headd.drivers.model import HeadModel
from headd.sim.unit import CameraTruth, UnitTruth

_FLIP_Y = np.diag([1.0, -1.0, 1.0])


def mount_rotation(camera: CameraTruth) -> np.ndarray:
    """The camera body on its vergence platform (platform frame, y up): roll about the
    optical axis, pitch about x (up), yaw about y (towards +x)."""
    roll, pitch, yaw = camera.mount_deg
    return rot_y(yaw) @ rot_x_up(pitch) @ rot_z(roll)


def true_camera_poses(model: HeadModel, unit: UnitTruth,
                      joints: Mapping[str, float]) -> tuple[CameraPose, CameraPose]:
    """Left and right camera poses of ``unit`` at the true joint angles ``joints``."""
    if unit.ideal:
        return camera_poses(model, joints)
    forward, right = unit.pan_axis_lean_deg
    # The pan axis's top leans towards +z by ``forward`` and towards +x by ``right``.
    lean = rot_z(-right) @ rot_x_up(-forward)
    head = lean @ rot_y(joints["pan"]) @ rot_x_up(joints["tilt"])
    up_mm, forward_mm = unit.tilt_axis_offset_mm
    middle = head @ np.array([0.0, up_mm, forward_mm])
    half = unit.baseline_mm / 2.0
    offset = model.geometry.optical_offset_mm
    poses = []
    for side, verg, cam in ((-1.0, joints["left_vergence"], unit.left),
                            (1.0, -joints["right_vergence"], unit.right)):
        platform = head @ rot_y(verg)
        pivot = middle + head @ np.array([side * half, 0.0, 0.0])
        body = platform @ mount_rotation(cam)
        centre = pivot + platform @ (np.array([0.0, 0.0, offset])
                                     + np.asarray(cam.centre_offset_mm, float))
        poses.append(CameraPose(rotation=_FLIP_Y @ body.T, centre=centre))
    return poses[0], poses[1]
