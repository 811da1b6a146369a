"""The head's kinematics: where each camera is and where it looks, from the joint angles.

World frame: origin at the mid-point of the baseline (the cyclopean point, on the
pan and tilt axes), x right, y up, z forward at pan = tilt = 0. Pan turns the head
about y (positive to the right), tilt about the head's x axis (positive up); each
camera's vergence turns it about the head's y axis through its rotation centre, at
x = -B/2 (left) and +B/2 (right), positive inward. The optical centre sits
``optical_offset_mm`` in front of the rotation centre along the optical axis.

A camera's own frame is OpenCV's: x right, y down, z along the optical axis, so a
point X_cam projects to (cx + f X/Z, cy + f Y/Z).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from headd.drivers.model import HeadModel

_FLIP_Y = np.diag([1.0, -1.0, 1.0])       # body frame (y up) <-> camera frame (y down)


def rot_y(deg: float) -> np.ndarray:
    """Rotation about +y (up) that turns +z towards +x by ``deg``."""
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_x_up(deg: float) -> np.ndarray:
    """Rotation about the x axis that turns +z towards +y (upwards) by ``deg``."""
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])


@dataclass(frozen=True)
class CameraPose:
    """A camera in the world: ``rotation`` maps world directions to camera coordinates
    (x right, y down, z forward); ``centre`` is the optical centre in mm."""

    rotation: np.ndarray
    centre: np.ndarray

    @property
    def axis(self) -> np.ndarray:
        """The optical axis, a unit vector in the world."""
        return self.rotation[2].copy()

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        return (np.asarray(points, float) - self.centre) @ self.rotation.T

    def ray(self, u: float, v: float, focal_px: float, cx: float, cy: float) -> np.ndarray:
        """The unit world direction seen at pixel (u, v)."""
        d = np.array([(u - cx) / focal_px, (v - cy) / focal_px, 1.0])
        w = self.rotation.T @ d
        return w / np.linalg.norm(w)


def head_rotation(pan_deg: float, tilt_deg: float) -> np.ndarray:
    """Head (body) frame to world: pan first (the base), then tilt."""
    return rot_y(pan_deg) @ rot_x_up(tilt_deg)


def rot_z(deg: float) -> np.ndarray:
    """Rotation about +z (forward) that turns +x towards +y by ``deg``."""
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class CameraMount:
    """How one camera sits on its vergence platform, from the model's: ``roll_deg``
    about its optical axis, ``pitch_deg`` about its x axis (up); its vergence axis
    ``pivot_mm`` (right, up, forward in the head frame) from the model's place; its
    optical centre ``centre_mm`` (right, forward on the platform) off the axis. A yaw
    is no parameter: it is the vergence encoder's zero (the two cannot be told apart)."""

    roll_deg: float = 0.0
    pitch_deg: float = 0.0
    pivot_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    centre_mm: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class Kinematics:
    """A head's kinematic parameters beside its model's; all zero is the model itself
    (``headd calibrate head`` measures them, docs/calibration.md).
    ``zero_offsets_deg``: per axis the encoder reading at which the axis is truly at its
    zero (true = read - offset): for pan the tilt axis square to the world's x, for tilt
    the head level about it, for a vergence its camera's optical axis square to the tilt
    axis (parallel optical axes); ``pan_lean_deg``: the pan axis's top leaning forward
    (+z) and to the right (+x)."""

    zero_offsets_deg: Mapping[str, float] = field(
        default_factory=lambda: {"pan": 0.0, "tilt": 0.0, "left_vergence": 0.0,
                                 "right_vergence": 0.0})
    pan_lean_deg: tuple[float, float] = (0.0, 0.0)
    left: CameraMount = CameraMount()
    right: CameraMount = CameraMount()

    @property
    def nominal(self) -> bool:
        return self == Kinematics()


NOMINAL = Kinematics()


@dataclass(frozen=True)
class Frame:
    """A frame's pose in its parent's: a point ``p`` of the frame is
    ``rotation @ p + origin`` in the parent (mm)."""

    rotation: np.ndarray
    origin: np.ndarray


# The frames of :func:`head_frames`, each with its parent ("world" the world frame).
FRAME_PARENTS = {"pan": "world", "tilt": "pan", "left_vergence": "tilt",
                 "right_vergence": "tilt", "left_optical": "left_vergence",
                 "right_optical": "right_vergence"}


def head_frames(model: HeadModel, joints: Mapping[str, float],
                kinematics: Kinematics = NOMINAL) -> dict[str, Frame]:
    """The head's chain of frames at these encoder readings (degrees), each in its parent
    (:data:`FRAME_PARENTS`): pan (the pan lean and angle), tilt, each camera's vergence
    platform (its pivot, its vergence angle) in the head's axes (x right, y up, z
    forward), and on each platform the camera's optical frame (OpenCV's axes: x right, y
    down, z forward; its mounting and optical centre), which does not move with the joints."""
    k = kinematics
    # An axis the head has not is a joint fixed at the mount's zero.
    true = {name: deg - k.zero_offsets_deg[name] for name, deg in model.joints(joints).items()}
    pan = rot_y(true["pan"])
    if k.pan_lean_deg != (0.0, 0.0):
        forward, right = k.pan_lean_deg
        pan = rot_z(-right) @ rot_x_up(-forward) @ pan
    zero = np.zeros(3)
    frames = {"pan": Frame(pan, zero), "tilt": Frame(rot_x_up(true["tilt"]), zero)}
    half = model.geometry.baseline_mm / 2.0
    offset = model.geometry.optical_offset_mm
    for side, name, verg, mount in ((-1.0, "left", true["left_vergence"], k.left),
                                    (1.0, "right", -true["right_vergence"], k.right)):
        # Inward: the left camera turns right (+), the right camera turns left (-).
        pivot = np.array([side * half, 0.0, 0.0]) + np.asarray(mount.pivot_mm, float)
        frames[f"{name}_vergence"] = Frame(rot_y(verg), pivot)
        body = np.eye(3)
        if mount.roll_deg or mount.pitch_deg:
            body = rot_x_up(mount.pitch_deg) @ rot_z(mount.roll_deg)
        right_mm, forward_mm = mount.centre_mm
        frames[f"{name}_optical"] = Frame(body @ _FLIP_Y,
                                          np.array([right_mm, 0.0, offset + forward_mm]))
    return frames


def camera_poses(model: HeadModel, joints: Mapping[str, float],
                 kinematics: Kinematics = NOMINAL) -> tuple[CameraPose, CameraPose]:
    """Left and right camera poses at the given joint angles (degrees): the encoder
    readings of a head of ``kinematics`` (by default the model's, whose readings are
    the true angles)."""
    frames = head_frames(model, joints, kinematics)
    head = frames["pan"].rotation @ frames["tilt"].rotation
    poses = []
    for name in ("left", "right"):
        platform, optical = frames[f"{name}_vergence"], frames[f"{name}_optical"]
        to_world = head @ platform.rotation @ optical.rotation      # camera -> world
        centre = head @ (platform.origin + platform.rotation @ optical.origin)
        poses.append(CameraPose(rotation=to_world.T, centre=centre))
    return poses[0], poses[1]


def project(pose: CameraPose, points: np.ndarray, focal_px: float, cx: float,
            cy: float) -> np.ndarray:
    """Pixel coordinates (N, 2) of world points (N, 3); NaN for points behind the camera."""
    cam = pose.to_camera(np.atleast_2d(points))
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.stack([cx + focal_px * cam[:, 0] / cam[:, 2],
                       cy + focal_px * cam[:, 1] / cam[:, 2]], axis=1)
    uv[cam[:, 2] <= 0] = np.nan
    return uv


def direction_angles(direction: np.ndarray) -> tuple[float, float]:
    """(azimuth, elevation) in degrees of a world direction: azimuth positive to the
    right of straight ahead, elevation positive up."""
    x, y, z = (float(c) for c in direction)
    return math.degrees(math.atan2(x, z)), math.degrees(math.atan2(y, math.hypot(x, z)))


def direction_of(azimuth_deg: float | np.ndarray, elevation_deg: float | np.ndarray
                 ) -> np.ndarray:
    """The unit world direction of (azimuth, elevation) in degrees: shape (3,), or
    (N, 3) for arrays of N."""
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    return np.stack([np.cos(el) * np.sin(az), np.sin(el), np.cos(el) * np.cos(az)], axis=-1)


def aim_right_camera(model: HeadModel, joints: Mapping[str, float], target: np.ndarray,
                     keep_pan: bool = True) -> dict[str, float]:
    """Tilt and right vergence (or, with ``keep_pan`` False, tilt and pan at the present
    right vergence) that put the world point ``target`` on the right camera's optical
    axis. Iterated, because the right camera's rotation centre moves with pan, and its
    optical centre with its own angles when it sits in front of the rotation centre.
    The result has all four joints: an axis the head has not at its fixed angle, or
    where this aim would need it (no plan for that head)."""
    result = model.joints(joints)
    for _ in range(8):
        _, right = camera_poses(model, result)
        pivot = right.centre - model.geometry.optical_offset_mm * right.axis
        d = np.asarray(target, float) - pivot
        d /= np.linalg.norm(d)
        # axis = R_y(pan) R_x(tilt) (-sin a_r, 0, cos a_r): tilt acts outside vergence.
        if keep_pan:
            x, y, z = rot_y(-result["pan"]) @ d
            result["tilt"] = math.degrees(math.atan2(y, z))
            result["right_vergence"] = -math.degrees(math.asin(max(-1.0, min(1.0, x))))
        else:
            a_r = math.radians(result["right_vergence"])
            tilt = math.asin(max(-1.0, min(1.0, d[1] / math.cos(a_r))))
            result["tilt"] = math.degrees(tilt)
            result["pan"] = math.degrees(
                math.atan2(d[0], d[2])
                - math.atan2(-math.sin(a_r), math.cos(tilt) * math.cos(a_r)))
    return result
