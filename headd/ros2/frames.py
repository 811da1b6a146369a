"""The head's frames as ROS 2 names and axes them (REP 103 and REP 105): ``base`` (the
world frame of :mod:`headd.drivers.kinematics`, its origin the cyclopean point) ->
``pan`` -> ``tilt`` -> ``left_vergence`` / ``right_vergence`` (each camera's vergence
platform) on /tf, at the joint angles; each platform -> its camera's ``*_optical`` frame
on /tf_static, which does not move with the joints. A head has the frames of its axes
and cameras (:func:`frame_names`): a UniSight's one camera is the right one.

The links' axes are ROS's (x forward, y left, z up); headd's are x right, y up, z
forward. An optical frame is OpenCV's (x right, y down, z forward), which is also ROS's
for a camera. Each name carries the frame prefix (the namespace less its leading slash:
``headd/kiel/base``).

Joints (:data:`JOINT_AXES`, the one conversion between headd's joint angles and ROS's):
a joint's position on ``joint_states`` is headd's encoder reading in radians, which is the
right-handed angle about the joint's axis in the URDF (:mod:`headd.ros2.urdf`): pan about
-z (positive turns right), tilt about -y (positive looks up), the left vergence about -z
and the right one about +z (positive turns inward). headd's frame is left-handed (x right,
y up, z forward), so its turns to the right and upwards are turns about ROS's negative
axes. An axis's zero offset (a head calibration's) is in its joint's origin.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from headd.drivers.interface import AxisState
from headd.drivers.kinematics import FRAME_PARENTS, Frame, Kinematics, head_frames
from headd.drivers.model import AXIS_NAMES, HeadModel

# ROS axes from headd's: x_ros = z, y_ros = -x, z_ros = y.
TO_ROS = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
MOVING = AXIS_NAMES
FIXED = ("left_optical", "right_optical")
# Each joint's axis in its own frame (ROS axes) about which its position turns it.
JOINT_AXES: dict[str, tuple[float, float, float]] = {
    "pan": (0.0, 0.0, -1.0), "tilt": (0.0, -1.0, 0.0),
    "left_vergence": (0.0, 0.0, -1.0), "right_vergence": (0.0, 0.0, 1.0)}
Transform = tuple[str, str, np.ndarray, np.ndarray]      # parent, child, rotation, xyz [m]


def frame_prefix(namespace: str) -> str:
    """``/headd/kiel`` -> ``headd/kiel/`` (the root namespace: no prefix)."""
    inner = namespace.strip("/")
    return f"{inner}/" if inner else ""


def joint_position(reading_deg: float) -> float:
    """A joint's position on ``joint_states`` [rad] (or velocity [rad/s]) of headd's reading
    [deg] (or speed [deg/s]), about its axis in :data:`JOINT_AXES`."""
    return math.radians(reading_deg)


def joint_reading(position_rad: float) -> float:
    """headd's reading [deg] (or speed [deg/s]) of a joint's position on ROS 2 [rad]."""
    return math.degrees(position_rad)


def joint_positions(states: Mapping[str, AxisState]) -> tuple[list[float], list[float]]:
    """The axes' positions [rad] and velocities [rad/s] as ``joint_states`` carries them."""
    return ([joint_position(s.position_deg) for s in states.values()],
            [joint_position(s.velocity_deg_s) for s in states.values()])


def frame_names(model: HeadModel) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The head's frames on /tf (each axis's, fixed or not, and its cameras' vergence
    platforms) and on /tf_static (its cameras' optical frames)."""
    sides = model.camera_sides
    moving = tuple(n for n in MOVING if n in ("pan", "tilt") or n.split("_")[0] in sides)
    return moving, tuple(f"{side}_optical" for side in sides)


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
