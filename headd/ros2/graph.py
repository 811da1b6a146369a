"""rmw_zenoh's conventions for what a ROS 2 node puts on Zenoh (its design document,
"Topic and Service name mapping", "Graph Cache" and the publishers' attachment, for
ROS 2 Jazzy):

* a topic's data on ``<domain_id>/<topic>/<DDS type name>/<type hash>``, the topic
  fully qualified less its leading slash (``/headd/kiel/joint_states`` ->
  ``headd/kiel/joint_states``), the type as DDS names it
  (``sensor_msgs::msg::dds_::JointState_``);
* the graph as liveliness tokens under ``@ros2_lv/<domain_id>/<session id>/...``: one
  per node (``NN``) and one per publisher (``MP``), subscription (``MS``) and service
  server (``SS``), each name with its ``/`` as ``%``;
* a service on the key of a topic of its name and type (``std_srvs::srv::dds_::Trigger_``,
  the service's own RIHS01 hash, not its request's), served by a queryable: a request is
  a query of the request's CDR with the attachment below (the client's sequence number,
  timestamp and GID), the response a reply of the response's CDR with the same sequence
  number and client GID;
* with each sample, an attachment of 33 bytes: the publisher's sequence number (int64,
  from 1), the source timestamp (int64 ns since the epoch), the length 16 (one LEB128
  byte) and the publisher's GID (16 bytes).

An entity's GID is rmw_zenoh's (``liveliness_utils.cpp``, ``Entity::Entity``): the
XXH3-128 hash of its whole token, its low 64 bits then its high 64 bits, each in the
machine's order (little-endian on every platform ROS 2 Jazzy runs on) — xxHash's
canonical (big-endian) digest, reversed. ``ros2 topic info -v`` and a subscriber's
``message_info.publisher_gid`` then show the GID headd sends.

A token's QoS chunk is rmw_zenoh's ``qos_to_keyexpr``:
``reliability:durability:history,depth:deadline_s,deadline_ns:lifespan_s,lifespan_ns:
liveliness,lease_s,lease_ns``, the policies as rmw's enum values. rmw_zenoh leaves a
field empty where it equals its own default; headd writes every one, since the defaults
changed between Jazzy releases (durability: transient_local before March 2025, volatile
after) and an empty field reads as the reader's default.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import xxhash

from headd.config.rosnames import name_problem

ADMIN_SPACE = "@ros2_lv"
NODE, PUBLISHER, SUBSCRIPTION, SERVICE = "NN", "MP", "MS", "SS"
# rmw's enum values (rmw/types.h) and its infinite duration (rmw/time.h), as s, ns.
RELIABLE, BEST_EFFORT = 1, 2
TRANSIENT_LOCAL, VOLATILE = 1, 2
KEEP_LAST = 1
AUTOMATIC = 1
INFINITE = (9223372036, 854775807)


@dataclass(frozen=True)
class Qos:
    """A publisher's QoS: rmw_zenoh's own default but for what is given (reliable,
    volatile, keep last 42; no deadline, no lifespan, liveliness automatic, no lease)."""

    depth: int = 42
    reliability: int = RELIABLE
    durability: int = VOLATILE
    history: int = KEEP_LAST
    deadline: tuple[int, int] = INFINITE
    lifespan: tuple[int, int] = INFINITE
    liveliness: int = AUTOMATIC
    lease: tuple[int, int] = INFINITE

    @property
    def transient_local(self) -> bool:
        return self.durability == TRANSIENT_LOCAL

    @property
    def reliable(self) -> bool:
        return self.reliability == RELIABLE

    def chunk(self) -> str:
        """The token's QoS chunk, every field written."""
        def pair(duration: tuple[int, int]) -> str:
            return f"{duration[0]},{duration[1]}"
        return (f"{self.reliability}:{self.durability}:{self.history},{self.depth}:"
                f"{pair(self.deadline)}:{pair(self.lifespan)}:{self.liveliness},"
                f"{pair(self.lease)}")


def reliable(depth: int) -> Qos:
    """Reliable, volatile, keep last ``depth``."""
    return Qos(depth=depth)


# Transient local, depth 1: a tf2 static broadcaster's (a latched topic); its last sample
# goes to every transient_local subscriber, however late it comes.
LATCHED = Qos(depth=1, durability=TRANSIENT_LOCAL)
# rmw's sensor data profile (rmw_qos_profile_sensor_data), which camera drivers use.
SENSOR_DATA = Qos(depth=5, reliability=BEST_EFFORT)


def gid_of(token: str) -> bytes:
    """rmw_zenoh's GID of the entity whose liveliness token is ``token``."""
    return xxhash.xxh3_128_digest(token.encode())[::-1]


def mangle(name: str) -> str:
    """A name as one chunk of a token: every ``/`` as ``%`` (an empty name as ``%``)."""
    return name.replace("/", "%") or "%"


def dds_type_name(ros_type: str) -> str:
    """``sensor_msgs/msg/JointState`` -> ``sensor_msgs::msg::dds_::JointState_`` (a
    service's: ``std_srvs/srv/Trigger`` -> ``std_srvs::srv::dds_::Trigger_``)."""
    package, kind, name = check_type(ros_type)
    return f"{package}::{kind}::dds_::{name}_"


def check_type(ros_type: str) -> tuple[str, str, str]:
    """(package, "msg" or "srv", name) of a message's or a service's type name."""
    parts = ros_type.split("/")
    if len(parts) != 3 or not all(parts) or parts[1] not in ("msg", "srv"):
        raise ValueError(f"ROS type {ros_type!r}: expected <package>/msg/<Name> or "
                         "<package>/srv/<Name>")
    return parts[0], parts[1], parts[2]


def qualified_topic(namespace: str, topic: str) -> str:
    """The topic's fully qualified name: ``topic`` if it starts with ``/``, else under
    ``namespace``."""
    if topic.startswith("/"):
        return topic
    return f"{namespace.rstrip('/')}/{topic}"


def check_name(what: str, name: str) -> None:
    """A ValueError naming ``what`` if ``name`` is no absolute ROS name."""
    problem = name_problem(name)
    if problem is not None:
        raise ValueError(f"{what} {name!r} is no absolute ROS name like /headd/kiel: "
                         f"{problem}")


@dataclass(frozen=True)
class Node:
    """A ROS 2 node as rmw_zenoh declares it: ``zid`` is the Zenoh session's id."""

    domain_id: int
    zid: str
    node_id: int
    namespace: str
    name: str
    enclave: str = ""

    @property
    def name_chunks(self) -> str:
        """Enclave, namespace and name, as the tokens of the node and its entities
        carry them."""
        return f"{mangle(self.enclave)}/{mangle(self.namespace)}/{self.name}"

    def token(self) -> str:
        """The node's liveliness token (its id twice, as rmw_zenoh writes it)."""
        return (f"{ADMIN_SPACE}/{self.domain_id}/{self.zid}/{self.node_id}/{self.node_id}/"
                f"{NODE}/{self.name_chunks}")

    def publisher(self, entity_id: int, topic: str, ros_type: str, type_hash: str,
                  qos: Qos = Qos()) -> Publication:
        return Publication(self, entity_id, qualified_topic(self.namespace, topic), ros_type,
                           type_hash, qos)

    def subscription(self, entity_id: int, topic: str, ros_type: str, type_hash: str,
                     qos: Qos = Qos(depth=10)) -> Publication:
        return Publication(self, entity_id, qualified_topic(self.namespace, topic), ros_type,
                           type_hash, qos, SUBSCRIPTION)

    def service(self, entity_id: int, name: str, ros_type: str, type_hash: str,
                qos: Qos = Qos(depth=10)) -> Publication:
        """A service server: its key the requests' (``ros_type`` the service's)."""
        return Publication(self, entity_id, qualified_topic(self.namespace, name), ros_type,
                           type_hash, qos, SERVICE)


@dataclass(frozen=True)
class Publication:
    """One entity of ``node`` on a topic or service (``kind``: a publisher, subscription or
    service server): its data key, its token and its GID."""

    node: Node
    entity_id: int
    topic: str              # fully qualified
    ros_type: str
    type_hash: str
    qos: Qos = Qos()
    kind: str = PUBLISHER

    def __post_init__(self) -> None:
        kind = check_type(self.ros_type)[1]
        if self.kind == SERVICE and kind != "srv":
            raise ValueError(f"a service's type is <package>/srv/<Name>, not {self.ros_type!r}")
        if self.kind != SERVICE and kind != "msg":
            raise ValueError(f"a topic's type is a message type <package>/msg/<Name>, not "
                             f"{self.ros_type!r}")

    def key(self) -> str:
        return (f"{self.node.domain_id}/{self.topic.strip('/')}/"
                f"{dds_type_name(self.ros_type)}/{self.type_hash}")

    def token(self) -> str:
        n = self.node
        return (f"{ADMIN_SPACE}/{n.domain_id}/{n.zid}/{n.node_id}/{self.entity_id}/"
                f"{self.kind}/{n.name_chunks}/{mangle(self.topic)}/"
                f"{mangle(dds_type_name(self.ros_type))}/{mangle(self.type_hash)}/"
                f"{self.qos.chunk()}")

    def gid(self) -> bytes:
        return gid_of(self.token())


def attachment(sequence: int, timestamp_ns: int, gid: bytes) -> bytes:
    """The 33 bytes rmw_zenoh sends with each sample."""
    if len(gid) != 16:
        raise ValueError(f"a GID is 16 bytes, not {len(gid)}")
    return struct.pack("<qqB", sequence, timestamp_ns, 16) + gid


def read_attachment(data: bytes) -> tuple[int, int, bytes]:
    """(sequence number, source timestamp [ns], GID) of an attachment."""
    if len(data) != 33 or data[16] != 16:
        raise ValueError(f"not an rmw_zenoh attachment ({len(data)} bytes)")
    sequence, stamp = struct.unpack_from("<qq", data)
    return sequence, stamp, bytes(data[17:])
