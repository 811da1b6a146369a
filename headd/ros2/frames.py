"""The head's frames as ROS 2 names and axes them (REP 103 and REP 105): ``base`` (the
world frame of :mod:`headd.drivers.kinematics`, its origin the cyclopean point) ->
``pan`` -> ``tilt`` -> ``left_vergence`` / ``right_vergence`` (each camera's vergence
platform) on /tf, at the joint angles; each platform -> its camera's ``*_optical`` frame
on /tf_static, which does not move with the joints.

The links' axes are ROS's (x forward, y left, z up); headd's are x right, y up, z
forward. An optical frame is OpenCV's (x right, y down, z forward), which is also ROS's
for a camera. Each name carries the frame prefix (the namespace less its leading slash:
``headd/kiel/base``).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from headd.drivers.kinematics import FRAME_PARENTS, Frame, Kinematics, head_frames
from headd.drivers.model import HeadModel

# ROS axes from headd's: x_ros = z, y_ros = -x, z_ros = y.
TO_ROS = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
MOVING = ("pan", "tilt", "left_vergence", "right_vergence")
FIXED = ("left_optical", "right_optical")
Transform = tuple[str, str, np.ndarray, np.ndarray]      # parent, child, rotation, xyz [m]


def frame_prefix(namespace: str) -> str:
    """``/headd/kiel`` -> ``headd/kiel/`` (the root namespace: no prefix)."""
    inner = namespace.strip("/")
    return f"{inner}/" if inner else ""


def to_ros(name: str, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
    """A frame's rotation and translation [m] in ROS axes (its parent a link)."""
    inner = frame.rotation if name in FIXED else frame.rotation @ TO_ROS.T
    return TO_ROS @ inner, TO_ROS @ frame.origin / 1000.0


def transforms(model: HeadModel, joints: Mapping[str, float], kinematics: Kinematics,
               prefix: str, names: tuple[str, ...]) -> list[Transform]:
    """The transforms of the frames ``names`` at these encoder readings [deg]."""
    frames = head_frames(model, joints, kinematics)
    out = []
    for name in names:
        parent = FRAME_PARENTS[name]
        rotation, xyz = to_ros(name, frames[name])
        out.append((prefix + ("base" if parent == "world" else parent), prefix + name,
                    rotation, xyz))
    return out


def world_to_ros_m(xyz_mm: np.ndarray) -> np.ndarray:
    """Points (..., 3) of headd's world frame [mm] in the base frame's axes [m]."""
    return np.asarray(xyz_mm, float) @ TO_ROS.T / 1000.0


def poses_in_base(model: HeadModel, joints: Mapping[str, float], kinematics: Kinematics,
                  prefix: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every frame on /tf and /tf_static (``base`` too) by its name: its rotation and
    translation [m] in ``base`` at these encoder readings [deg] (a point ``p`` of the
    frame is ``rotation @ p + translation`` in base)."""
    poses = {prefix + "base": (np.eye(3), np.zeros(3))}
    for parent, child, rotation, xyz in transforms(model, joints, kinematics, prefix,
                                                   MOVING + FIXED):
        if parent in poses:          # parents come first; an axis the head has not: none
            r, t = poses[parent]
            poses[child] = (r @ rotation, r @ xyz + t)
    return poses
