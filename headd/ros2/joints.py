"""How a ROS 2 joint value reads as headd's axis angle, and back: the one place that
says it (``joint_states`` out, ``joint_command`` in). A joint keeps its axis's name
(``pan``, ``tilt``, ``left_vergence``, ``right_vergence``) and is in radians; its value
is ``SIGNS[name]`` times the axis's angle. Every sign is +1 today: the joints keep
headd's own signs (issue 31's item 3 is to make them agree with /tf: that edit is here
and nowhere else)."""

from __future__ import annotations

import math

SIGNS: dict[str, float] = {"pan": 1.0, "tilt": 1.0, "left_vergence": 1.0,
                           "right_vergence": 1.0}


def to_ros(name: str, degrees: float) -> float:
    """An axis's angle or speed [deg, deg/s] as its joint's [rad, rad/s]."""
    return SIGNS.get(name, 1.0) * math.radians(degrees)


def from_ros(name: str, radians: float) -> float:
    """A joint's value or speed [rad, rad/s] as its axis's [deg, deg/s]."""
    return SIGNS.get(name, 1.0) * math.degrees(radians)
