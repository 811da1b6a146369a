"""Depth from the vergence angles (Hansen & Sommer eq. 9; Interaction Range eq. 1) and its
theoretical error.

Angles in degrees, vergence positive inward; the baseline joins the two rotation
centres, and the cyclopean point is its middle. The optical axes intersect in the
vergence plane at x = B sin(a_l - a_r) / (2 sin(a_l + a_r)),
z = B cos(a_l) cos(a_r) / sin(a_l + a_r); eq. 9 is the distance of that point from
the cyclopean point, and gamma its direction (positive to the right). The optical
centres may sit in front of the rotation centres (the humanoid head): they lie on the axes,
so the intersection does not change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from headd.drivers.kinematics import direction_angles, head_rotation


@dataclass(frozen=True)
class Fixation:
    z_mm: float             # distance from the cyclopean point (eq. 9)
    gamma_deg: float        # cyclopean gaze angle in the vergence plane, positive right


def triangulate(left_vergence_deg: float, right_vergence_deg: float,
                baseline_mm: float) -> Fixation | None:
    """Eq. 9. None when the axes do not meet in front of the head."""
    al, ar = math.radians(left_vergence_deg), math.radians(right_vergence_deg)
    s = math.sin(al + ar)
    if s <= 1e-12 or math.cos(al) <= 0 or math.cos(ar) <= 0:
        return None
    z2 = baseline_mm ** 2 * (math.sin(al - ar) ** 2 / (4 * s ** 2)
                             + math.cos(ar) ** 2 * math.cos(al) ** 2 / s ** 2)
    gamma = math.atan(math.sin(al - ar) / (2 * math.cos(al) * math.cos(ar)))
    return Fixation(math.sqrt(z2), math.degrees(gamma))


def symmetric_depth(vergence_deg: float, baseline_mm: float) -> float:
    """Interaction Range eq. 1: z = b / (2 tan(theta_v / 2)), theta_v = theta_left + theta_right."""
    if vergence_deg <= 0:
        return math.inf
    return baseline_mm / (2 * math.tan(math.radians(vergence_deg) / 2))


def fixation_direction(fixation: Fixation, pan_deg: float, tilt_deg: float) -> tuple[float, float]:
    """(azimuth, elevation) in the world of a fixation made at these pan and tilt angles."""
    g = math.radians(fixation.gamma_deg)
    world = head_rotation(pan_deg, tilt_deg) @ np.array([math.sin(g), 0.0, math.cos(g)])
    return direction_angles(world)


def symmetric_angles(z_mm: float, baseline_mm: float) -> float:
    """The vergence angle of each camera that fixates a point straight ahead at ``z_mm``."""
    return math.degrees(math.atan2(baseline_mm / 2, z_mm))


def vergence_relative_error(z_mm: float, baseline_mm: float, resolution_deg: float) -> float:
    """Hansen & Sommer §5.2: the relative depth error dZ/Z of a symmetric fixation at ``z_mm``
    when each vergence axis is off by its resolution in the same sense (the worst case)."""
    a = symmetric_angles(z_mm, baseline_mm)
    near = triangulate(a + resolution_deg, a + resolution_deg, baseline_mm)
    assert near is not None
    return abs(z_mm - near.z_mm) / z_mm


def vergence_sigma_mm(z_mm: float, baseline_mm: float, resolution_deg: float) -> float:
    """The standard deviation of a vergence depth from the encoders' quantisation alone:
    each angle uniform within one count (sigma = resolution / sqrt 12), and
    dZ = Z^2 / B * d(a_l + a_r) near a symmetric fixation."""
    sigma_sum = math.radians(resolution_deg) * math.sqrt(2.0 / 12.0)
    return z_mm * z_mm / baseline_mm * sigma_sum
