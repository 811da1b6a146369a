"""The ROS 2 Jazzy message types headd publishes, from ``rosbags`` (its type store of
Jazzy's definitions, CDR serialisation and RIHS01 type hashes: what would otherwise be
written and kept up to date by hand), and headd's state and depth points as those
messages."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from functools import lru_cache
from typing import Any

import numpy as np

from headd.drivers.interface import AxisState
from headd.ros2.frames import joint_positions

JOINT_STATE = "sensor_msgs/msg/JointState"
POINT_STAMPED = "geometry_msgs/msg/PointStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
POINT_CLOUD2 = "sensor_msgs/msg/PointCloud2"
STRING = "std_msgs/msg/String"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
PUBLISHED = (JOINT_STATE, POINT_STAMPED, TF_MESSAGE, COMPRESSED_IMAGE, CAMERA_INFO,
             POINT_CLOUD2, IMAGE, STRING, DIAGNOSTIC_ARRAY)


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
    """The axes as a ``sensor_msgs/msg/JointState`` (radians, rad/s about each joint's axis,
    :data:`headd.ros2.frames.JOINT_AXES`; no effort), CDR."""
    store = typestore()
    positions, velocities = joint_positions(states)
    msg = store.types[JOINT_STATE](
        header=header(time_s, ""), name=list(states),
        position=np.array(positions, np.float64), velocity=np.array(velocities, np.float64),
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


def _vector3(store: Any, xyz: np.ndarray) -> Any:
    return store.types["geometry_msgs/msg/Vector3"](x=float(xyz[0]), y=float(xyz[1]),
                                                    z=float(xyz[2]))


def _quaternion(store: Any, rotation: np.ndarray) -> Any:
    """A rotation matrix as a unit quaternion (through its axis and angle)."""
    import cv2

    rvec, _ = cv2.Rodrigues(np.asarray(rotation, np.float64))
    angle = float(np.linalg.norm(rvec))
    axis = rvec.ravel() / angle if angle > 0 else np.zeros(3)
    s = math.sin(angle / 2)
    return store.types["geometry_msgs/msg/Quaternion"](x=float(axis[0] * s), y=float(axis[1] * s),
                                                       z=float(axis[2] * s),
                                                       w=math.cos(angle / 2))


def tf_message(transforms: Sequence[tuple[str, str, np.ndarray, np.ndarray]],
               time_s: float) -> bytes:
    """(parent, child, rotation, translation [m]) each as one ``TransformStamped`` of a
    ``tf2_msgs/msg/TFMessage``, CDR: a point ``p`` of the child is ``rotation @ p +
    translation`` in the parent."""
    store = typestore()
    t = store.types
    items = [t["geometry_msgs/msg/TransformStamped"](
        header=header(time_s, parent), child_frame_id=child,
        transform=t["geometry_msgs/msg/Transform"](translation=_vector3(store, xyz),
                                                   rotation=_quaternion(store, rotation)))
        for parent, child, rotation, xyz in transforms]
    return bytes(store.serialize_cdr(t[TF_MESSAGE](transforms=items), TF_MESSAGE))


def point_cloud(points_m: np.ndarray, time_s: float, frame_id: str) -> bytes:
    """Points (N, 3) in metres as an unordered ``sensor_msgs/msg/PointCloud2`` of float32
    x, y, z, CDR."""
    store = typestore()
    t = store.types
    field = t["sensor_msgs/msg/PointField"]
    xyz = np.ascontiguousarray(np.asarray(points_m, np.float32).reshape(-1, 3))
    fields = [field(name=name, offset=4 * i, datatype=field.FLOAT32, count=1)
              for i, name in enumerate("xyz")]
    msg = t[POINT_CLOUD2](header=header(time_s, frame_id), height=1, width=len(xyz),
                          fields=fields, is_bigendian=False, point_step=12,
                          row_step=12 * len(xyz), data=xyz.view(np.uint8).ravel(),
                          is_dense=True)
    return bytes(store.serialize_cdr(msg, POINT_CLOUD2))


def compressed_image(data: bytes, image_format: str, time_s: float, frame_id: str) -> bytes:
    """An encoded image (``image_format`` as image_transport names it, e.g.
    ``mono8; jpeg compressed mono8``) as a ``sensor_msgs/msg/CompressedImage``, CDR."""
    store = typestore()
    msg = store.types[COMPRESSED_IMAGE](header=header(time_s, frame_id), format=image_format,
                                        data=np.frombuffer(data, np.uint8))
    return bytes(store.serialize_cdr(msg, COMPRESSED_IMAGE))


def camera_info(width: int, height: int, K: np.ndarray, dist: np.ndarray, time_s: float,
                frame_id: str) -> bytes:
    """A camera of matrix ``K`` and plumb-bob ``dist`` (5) as a ``sensor_msgs/msg/
    CameraInfo`` of an image not rectified: R the identity, P = [K | 0], CDR."""
    store = typestore()
    t = store.types
    P = np.hstack([np.asarray(K, np.float64), np.zeros((3, 1))])
    roi = t["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                do_rectify=False)
    msg = t[CAMERA_INFO](header=header(time_s, frame_id), height=height, width=width,
                         distortion_model="plumb_bob",
                         d=np.asarray(dist, np.float64).ravel(),
                         k=np.asarray(K, np.float64).ravel(), r=np.eye(3).ravel(),
                         p=P.ravel(), binning_x=0, binning_y=0, roi=roi)
    return bytes(store.serialize_cdr(msg, CAMERA_INFO))


def image(pixels: np.ndarray, time_s: float, frame_id: str) -> bytes:
    """An 8-bit grey (``mono8``) or BGR (``bgr8``) image as a ``sensor_msgs/msg/Image``,
    CDR."""
    store = typestore()
    data = np.ascontiguousarray(pixels, np.uint8)
    height, width = data.shape[:2]
    channels = 1 if data.ndim == 2 else data.shape[2]
    msg = store.types[IMAGE](header=header(time_s, frame_id), height=height, width=width,
                             encoding="mono8" if channels == 1 else "bgr8", is_bigendian=0,
                             step=width * channels, data=data.ravel())
    return bytes(store.serialize_cdr(msg, IMAGE))


def image_pixels(message: Any) -> np.ndarray:
    """The pixels of a decoded ``sensor_msgs/msg/Image`` of mono8 or bgr8."""
    channels = {"mono8": 1, "bgr8": 3}.get(message.encoding)
    if channels is None:
        raise ValueError(f"an image of encoding {message.encoding!r}: expected mono8 or bgr8")
    shape = (message.height, message.width) + ((channels,) if channels > 1 else ())
    rows = np.asarray(message.data, np.uint8).reshape(message.height, message.step)
    return rows[:, :message.width * channels].reshape(shape).copy()


def string(text: str) -> bytes:
    """A ``std_msgs/msg/String``, CDR."""
    store = typestore()
    return bytes(store.serialize_cdr(store.types[STRING](data=text), STRING))


# A DiagnosticStatus: level (0 OK, 1 WARN, 2 ERROR, 3 STALE), name, message, hardware id,
# and its key-value pairs.
Status = tuple[int, str, str, str, Mapping[str, str]]


def diagnostic_array(statuses: Sequence[Status], time_s: float) -> bytes:
    """Statuses as a ``diagnostic_msgs/msg/DiagnosticArray``, CDR."""
    store = typestore()
    t = store.types
    items = [t["diagnostic_msgs/msg/DiagnosticStatus"](
        level=level, name=name, message=message, hardware_id=hardware_id,
        values=[t["diagnostic_msgs/msg/KeyValue"](key=k, value=v) for k, v in values.items()])
        for level, name, message, hardware_id, values in statuses]
    msg = t[DIAGNOSTIC_ARRAY](header=header(time_s, ""), status=items)
    return bytes(store.serialize_cdr(msg, DIAGNOSTIC_ARRAY))
