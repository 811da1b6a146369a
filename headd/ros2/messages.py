"""The ROS 2 Jazzy message types headd publishes, from ``rosbags`` (its type store of
Jazzy's definitions, CDR serialisation and RIHS01 type hashes: what would otherwise be
written and kept up to date by hand), and headd's state and depth points as those
messages."""

from __future__ import annotations

import math
from collections.abc import Mapping
from functools import lru_cache
from typing import Any

import numpy as np

from headd.drivers.interface import AxisState

JOINT_STATE = "sensor_msgs/msg/JointState"
POINT_STAMPED = "geometry_msgs/msg/PointStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
POINT_CLOUD2 = "sensor_msgs/msg/PointCloud2"
PUBLISHED = (JOINT_STATE, POINT_STAMPED, TF_MESSAGE, COMPRESSED_IMAGE, CAMERA_INFO,
             POINT_CLOUD2)


@lru_cache(maxsize=1)
def typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def type_hash(ros_type: str) -> str:
    """The type's RIHS01 hash (``RIHS01_`` and 64 hex digits)."""
    return typestore().hash_rihs01(ros_type)


def stamp(time_s: float) -> Any:
    """A ``builtin_interfaces/msg/Time`` of a time in seconds since the epoch."""
    t = typestore().types["builtin_interfaces/msg/Time"]
    sec = math.floor(time_s)
    return t(sec=sec, nanosec=min(999_999_999, round((time_s - sec) * 1e9)))


def header(time_s: float, frame_id: str) -> Any:
    return typestore().types["std_msgs/msg/Header"](stamp=stamp(time_s), frame_id=frame_id)


def joint_state(states: Mapping[str, AxisState], time_s: float) -> bytes:
    """The axes as a ``sensor_msgs/msg/JointState`` (radians, rad/s; no effort), CDR."""
    store = typestore()
    names = list(states)
    msg = store.types[JOINT_STATE](
        header=header(time_s, ""), name=names,
        position=np.radians([states[n].position_deg for n in names]).astype(np.float64),
        velocity=np.radians([states[n].velocity_deg_s for n in names]).astype(np.float64),
        effort=np.zeros(0, np.float64))
    return bytes(store.serialize_cdr(msg, JOINT_STATE))


def point_stamped(xyz_mm: tuple[float, float, float], time_s: float, frame_id: str) -> bytes:
    """A point in millimetres as a ``geometry_msgs/msg/PointStamped`` in metres, CDR."""
    store = typestore()
    x, y, z = (v / 1000.0 for v in xyz_mm)
    msg = store.types[POINT_STAMPED](header=header(time_s, frame_id),
                                     point=store.types["geometry_msgs/msg/Point"](x=x, y=y, z=z))
    return bytes(store.serialize_cdr(msg, POINT_STAMPED))


def decode(data: bytes, ros_type: str) -> Any:
    return typestore().deserialize_cdr(data, ros_type)
