"""The head as a URDF, published on ``robot_description``: a link for each frame of /tf
and /tf_static (:mod:`headd.ros2.frames`, their names with the frame prefix), a joint
for each axis of the head's shape, revolute about its axis in
:data:`~headd.ros2.frames.JOINT_AXES` within the axis's soft limits and speed (a joint
an axis of another shape has is fixed where the head holds it), and a fixed joint from
each camera's vergence platform to its optical frame (REP 103).

Each joint's origin is its frame at the reading 0, from the same kinematics as /tf (a
head calibration's, with its zero offsets, pan lean, pivots and optical centres): a
joint turns about an axis of its own frame, so the frame at reading ``q`` is the origin
turned by ``q`` about the axis, and the URDF's forward kinematics at the published
``joint_states`` is the published /tf. The effort limit is 0: headd knows no torques.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from headd.drivers.kinematics import Kinematics
from headd.drivers.model import HeadModel
from headd.ros2.frames import JOINT_AXES, frame_names, joint_position, transforms


def rpy(rotation: np.ndarray) -> tuple[float, float, float]:
    """URDF's roll, pitch, yaw of a rotation: ``Rz(yaw) @ Ry(pitch) @ Rx(roll)``."""
    r = np.asarray(rotation, float)
    pitch = math.atan2(-r[2, 0], math.hypot(r[0, 0], r[1, 0]))
    if math.hypot(r[0, 0], r[1, 0]) < 1e-12:         # pitch +-90 deg: roll taken as 0
        return 0.0, pitch, math.atan2(-r[0, 1], r[1, 1])
    return math.atan2(r[2, 1], r[2, 2]), pitch, math.atan2(r[1, 0], r[0, 0])


def _numbers(values: object) -> str:
    return " ".join(repr(float(v)) for v in values)      # repr: exact round trip


def robot_description(model: HeadModel, kinematics: Kinematics, prefix: str) -> str:
    """The URDF (XML text) of ``model`` with ``kinematics``, its links named with
    ``prefix`` (``headd/kiel/``) as on /tf."""
    robot = ET.Element("robot", name=(prefix.strip("/").replace("/", "_") or "headd"))
    ET.SubElement(robot, "link", name=f"{prefix}base")
    moving, fixed = frame_names(model)
    at_zero = {name: 0.0 for name in model.axes}
    for parent, child, rotation, xyz in transforms(model, at_zero, kinematics, prefix,
                                                   moving + fixed):
        ET.SubElement(robot, "link", name=child)
        frame = child.removeprefix(prefix)
        axis = model.axes.get(frame)
        joint = ET.SubElement(robot, "joint", name=frame if frame in JOINT_AXES
                              else f"{frame}_mount", type="revolute" if axis else "fixed")
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link=child)
        ET.SubElement(joint, "origin", xyz=_numbers(xyz), rpy=_numbers(rpy(rotation)))
        if axis is not None:
            ET.SubElement(joint, "axis", xyz=_numbers(JOINT_AXES[frame]))
            ET.SubElement(joint, "limit", lower=repr(joint_position(axis.min_deg)),
                          upper=repr(joint_position(axis.max_deg)), effort="0.0",
                          velocity=repr(joint_position(axis.speed_deg_s)))
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
