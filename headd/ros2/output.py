"""The daemon as a ROS 2 node on its own Zenoh session (rmw_zenoh's conventions,
:mod:`headd.ros2.graph`): its graph tokens, and its topics put through the bus's queue
with rmw_zenoh's attachment, so that a slow subscriber never holds up the daemon.

Topics (relative ones under the namespace): ``joint_states`` and ``/tf`` at the state
rate; ``/tf_static`` and ``robot_description`` (:mod:`headd.ros2.urdf`) once, when the
node opens, latched (transient_local: the bus keeps the last sample for each
transient_local subscriber that comes later, as rmw_zenoh's publishers do);
``/diagnostics`` (:mod:`headd.ros2.diagnostics`) once a second; ``depth_point`` per
fixation and ``depth_map`` after each; each camera's
``image_raw/compressed`` and ``camera_info`` at ``ros2.image_rate_hz``, and, while
someone subscribes to it, its ``image_raw`` (every frame the control loop grabs, whole:
what ``headd record --images`` records, and a replay needs) (:mod:`headd.ros2.images`),
the images on the sensor-data QoS (best effort) as camera drivers publish them.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from headd.depth import DepthMap
from headd.drivers.interface import AxisState
from headd.drivers.kinematics import NOMINAL, Kinematics, direction_of
from headd.drivers.model import AXIS_NAMES, HeadModel
from headd.ros2 import messages as msg
from headd.ros2.diagnostics import Diagnostics, Health
from headd.ros2.frames import (
    TO_ROS,
    Transform,
    frame_names,
    frame_prefix,
    transforms,
    world_to_ros_m,
)
from headd.ros2.graph import LATCHED, SENSOR_DATA, Node, Publication, Qos, attachment, reliable
from headd.ros2.urdf import robot_description

NODE_NAME = "headd"
# name: (topic, type, QoS). A name is also the publisher's on the bus ("ros2/"). A topic
# of QoS LATCHED is transient_local: put once, it reaches every subscriber that asks for
# its history (Ros2Output.open, Bus.declare).
TOPICS: dict[str, tuple[str, str, Qos]] = {
    "joint_states": ("joint_states", msg.JOINT_STATE, reliable(10)),
    "tf": ("/tf", msg.TF_MESSAGE, reliable(100)),
    "tf_static": ("/tf_static", msg.TF_MESSAGE, LATCHED),
    "robot_description": ("robot_description", msg.STRING, LATCHED),
    "diagnostics": ("/diagnostics", msg.DIAGNOSTIC_ARRAY, reliable(10)),
    "depth_point": ("depth_point", msg.POINT_STAMPED, reliable(10)),
    "depth_map": ("depth_map", msg.POINT_CLOUD2, reliable(1)),
    **{f"{side}_{kind}": (f"{side}/{topic}", ros_type, SENSOR_DATA)
       for side in ("left", "right")
       for kind, topic, ros_type in (("image", "image_raw/compressed", msg.COMPRESSED_IMAGE),
                                     ("camera_info", "camera_info", msg.CAMERA_INFO),
                                     ("raw", "image_raw", msg.IMAGE))},
}


class Sink(Protocol):
    """Where the samples go: the daemon's bus (:class:`headd.bus.Bus`)."""

    @property
    def zid(self) -> str: ...

    def declare(self, name: str, key: str, encoding: object = None, *,
                lossless: bool = False, reliable: bool = True, history: int = 0) -> None: ...
    def declare_token(self, key: str) -> None: ...
    def matching(self, name: str) -> bool: ...
    def publish_bytes(self, name: str, payload: bytes, attachment: bytes | None = None
                      ) -> None: ...


@dataclass
class Ros2Output:
    """``kinematics``: the frames' (the head calibration's, or the model's)."""

    sink: Sink
    model: HeadModel
    domain_id: int
    namespace: str
    kinematics: Kinematics = NOMINAL
    publications: dict[str, Publication] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.prefix = frame_prefix(self.namespace)
        self.moving, self.fixed = frame_names(self.model)
        self._description = msg.string(robot_description(self.model, self.kinematics,
                                                         self.prefix))
        self._sequences = {name: itertools.count(1) for name in TOPICS}
        self._diagnostics = Diagnostics(self.namespace.strip("/") or NODE_NAME)

    def open(self) -> None:
        """The node's token, each topic's publisher and token; then the latched topics,
        ``/tf_static`` and ``robot_description``."""
        node = self.node = Node(self.domain_id, self.sink.zid, 0, self.namespace, NODE_NAME)
        self.sink.declare_token(node.token())
        for entity_id, (name, (topic, ros_type, qos)) in enumerate(TOPICS.items(), 1):
            pub = node.publisher(entity_id, topic, ros_type, msg.type_hash(ros_type), qos)
            self.publications[name] = pub
            # CDR: Zenoh's bytes; the whole frames lossless (a replay needs every one), so
            # reliable on Zenoh whatever their QoS says (a best effort sample is dropped
            # under congestion: measured, 6 of 154 frames in a recording).
            lossless = name.endswith("_raw")
            self.sink.declare(f"ros2/{name}", pub.key(), lossless=lossless,
                              reliable=qos.reliable or lossless,
                              history=qos.depth if qos.transient_local else 0)
            self.sink.declare_token(pub.token())
        # The optical frames do not move with the joints: any readings give them.
        self.put("tf_static", msg.tf_message(self.frames(dict.fromkeys(AXIS_NAMES, 0.0),
                                                         self.fixed), time.time()))
        self.put("robot_description", self._description)

    def wanted(self, name: str) -> bool:
        """Whether anyone subscribes to topic ``name``."""
        return self.sink.matching(f"ros2/{name}")

    def put(self, name: str, payload: bytes) -> None:
        gid = self.publications[name].gid()
        self.sink.publish_bytes(f"ros2/{name}", payload,
                                attachment(next(self._sequences[name]), time.time_ns(), gid))

    # ---- what the daemon publishes ---------------------------------------------------
    def joints(self, states: Mapping[str, AxisState], time_s: float) -> None:
        """``joint_states`` and ``/tf``."""
        self.put("joint_states", msg.joint_state(states, time_s))
        readings = {name: s.position_deg for name, s in states.items()}
        self.put("tf", msg.tf_message(self.frames(readings, self.moving), time_s))

    def diagnostics(self, health: Health, time_s: float) -> None:
        """``/diagnostics`` of the daemon's ``health``."""
        self.put("diagnostics", msg.diagnostic_array(self._diagnostics.statuses(health), time_s))

    def frames(self, readings: Mapping[str, float], names: tuple[str, ...]
               ) -> list[Transform]:
        return transforms(self.model, readings, self.kinematics, self.prefix, names)

    def depth_point(self, azimuth_deg: float, elevation_deg: float, z_mm: float,
                    time_s: float) -> None:
        xyz_mm = TO_ROS @ (direction_of(azimuth_deg, elevation_deg) * z_mm)
        self.put("depth_point", msg.point_stamped(tuple(xyz_mm), time_s, self.prefix + "base"))

    def depth_map(self, depth_map: DepthMap, time_s: float) -> None:
        cells = np.array(depth_map.points(), float).reshape(-1, 3)
        xyz = cells[:, 2:3] * direction_of(cells[:, 0], cells[:, 1]).reshape(-1, 3)
        self.put("depth_map", msg.point_cloud(world_to_ros_m(xyz), time_s,
                                              self.prefix + "base"))
