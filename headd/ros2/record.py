"""``headd record``: a running daemon's samples into a ROS 2 bag, as they come.

It records headd's own JSON topics (each key ``K`` as topic ``/K``, a
``std_msgs/msg/String``; not the cameras' JPEGs on ``camera/<side>``) and the daemon's
ROS 2 topics (:data:`headd.ros2.output.TOPICS`, on rmw_zenoh's keys); the whole frames
(``*/image_raw``, every frame the control loop grabs) only when asked: subscribing to
them is what makes the daemon send them.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from headd.bus import Client
from headd.bus.client import undeclare_all
from headd.ros2.bag import BagWriter
from headd.ros2.graph import Qos, dds_type_name
from headd.ros2.messages import IMAGE, TF_MESSAGE
from headd.ros2.output import TOPICS


@dataclass(frozen=True)
class RecordSettings:
    head: str
    domain_id: int = 0
    namespace: str = ""            # empty: /headd/<head>
    images: bool = False           # the whole frames too

    @property
    def node_namespace(self) -> str:
        return self.namespace or f"/headd/{self.head}"


def ros_keys(settings: RecordSettings) -> list[tuple[str, str, int]]:
    """(key expression, type, history) of each of the daemon's ROS 2 topics to record, by
    the type in rmw_zenoh's key (a subscription declared before the daemon is up: nothing
    is missed of a daemon that starts after it); history: how many samples to ask of a
    transient_local publisher (its depth: a recording started late has /tf_static too)."""
    ns = settings.node_namespace.strip("/")
    types = sorted({ros_type for _, ros_type, _ in TOPICS.values()})
    if not settings.images:
        types.remove(IMAGE)

    def history(qoses: list[Qos]) -> int:
        return max((q.depth for q in qoses if q.transient_local), default=0)
    keys = [(f"{settings.domain_id}/{ns}/**/{dds_type_name(t)}/*", t,
             history([q for topic, ros_type, q in TOPICS.values()
                      if ros_type == t and not topic.startswith("/")])) for t in types]
    keys += [(f"{settings.domain_id}/{topic.strip('/')}/{dds_type_name(TF_MESSAGE)}/*",
              TF_MESSAGE, history([qos])) for topic, ros_type, qos in TOPICS.values()
             if ros_type == TF_MESSAGE]
    return keys


def topic_of(key: str) -> str:
    """``0/headd/kiel/joint_states/<type>/<hash>`` -> ``/headd/kiel/joint_states``."""
    return "/" + "/".join(key.split("/")[1:-2])


class Recording:
    """The subscriptions that write into ``bag``; :meth:`stop` ends them."""

    def __init__(self, client: Client, bag: BagWriter, settings: RecordSettings) -> None:
        self.client = client
        self.bag = bag
        self.settings = settings
        self.started = time.monotonic()
        self.gone = threading.Event()          # the daemon's token went
        self.failed: str | None = None         # the first write that failed, and why
        self.ended = threading.Event()         # gone, or failed
        self._json_topics: set[str] = set()    # headd's own, as written
        self._subscribers: list = []

    def start(self) -> None:
        """Subscribe: the daemon's end, its JSON, its ROS 2 topics."""
        client = self.client
        self._subscribers.append(client.when_gone(self._gone))
        self._subscribers.append(client.subscribe_bytes(f"{client.prefix}/**", self._json))
        for key, ros_type, history in ros_keys(self.settings):
            self._subscribers.append(client.subscribe_bytes(key, self._ros(ros_type), history))

    def _gone(self) -> None:
        self.gone.set()
        self.ended.set()

    def _write(self, write: Callable[[], None]) -> None:
        """On a Zenoh thread: one write, its failure kept (and the recording ended)."""
        try:
            write()
        except Exception as err:               # a full disk, rosbags refusing a message
            if self.failed is None:
                self.failed = f"writing {self.bag.path} failed: {err}"
            self.ended.set()

    def _json(self, key: str, payload: bytes) -> None:
        if key.startswith(f"{self.client.prefix}/camera/"):
            return          # JPEGs, not JSON: the ROS 2 images are the bag's pictures
        text = payload.decode("utf-8", "replace")
        self._json_topics.add(f"/{key}")
        self._write(lambda: self.bag.write_text(f"/{key}", time.time_ns(), text))

    def _ros(self, ros_type: str) -> Callable[[str, bytes], None]:
        def write(key: str, payload: bytes) -> None:
            self._write(lambda: self.bag.write(topic_of(key), ros_type, time.time_ns(), payload))
        return write

    @property
    def ros_messages(self) -> int:
        """Messages of the ROS 2 topics written so far (not headd's JSON)."""
        return sum(n for topic, n in self.bag.counts.items()
                   if topic not in self._json_topics)

    def progress(self) -> str:
        bag = self.bag
        return (f"recording {bag.path}: {bag.messages} messages, {bag.bytes / 1e6:.1f} MB, "
                f"{time.monotonic() - self.started:.1f} s")

    def stop(self) -> None:
        """No more samples; then the bag closed."""
        undeclare_all(self._subscribers)
        self.bag.close()
