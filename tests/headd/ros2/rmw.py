"""What a ROS 2 node on rmw_zenoh (Jazzy) does to read a topic, written from rmw_zenoh's
source and no headd code: its tokens parsed, a transient_local subscription made as
``rmw_subscription_data.cpp`` makes one, a GID as ``liveliness_utils.cpp`` computes it."""

from __future__ import annotations

from collections.abc import Callable

import xxhash
import zenoh
import zenoh.ext

TRANSIENT_LOCAL, RELIABLE = "1", "1"


def publishers(session: zenoh.Session, keyexpr: str = "@ros2_lv/0/**",
               timeout_s: float = 5.0) -> dict[str, dict[str, str]]:
    """Each publisher token's topic -> its token, data key, depth, durability and
    reliability: ``@ros2_lv/<domain>/<zid>/<nid>/<id>/MP/<enclave>/<ns>/<node>/<topic>/
    <type>/<hash>/<rel>:<dur>:<hist>,<depth>:...``, each name's ``/`` as ``%``."""
    found = {}
    for reply in session.liveliness().get(keyexpr, timeout=timeout_s):
        if reply.ok is None:
            continue
        token = str(reply.ok.key_expr)
        chunks = token.split("/")
        if chunks[5] != "MP":
            continue
        topic = chunks[9].replace("%", "/")
        reliability, durability, history = chunks[12].split(":")[:3]
        found[topic] = {"token": token, "depth": history.split(",")[1],
                        "key": f"{chunks[1]}/{topic.strip('/')}/{chunks[10]}/{chunks[11]}",
                        "durability": durability, "reliability": reliability}
    return found


def subscribe(session: zenoh.Session, publisher: dict[str, str],
              callback: Callable[[zenoh.Sample], None]) -> object:
    """A subscription to a publisher found by :func:`publishers`: a transient_local one
    (zenoh-ext's advanced subscriber: detected by liveliness, asking every publisher, a
    late one too, for its last ``depth`` samples; a reliable one's heartbeat followed) for
    a transient_local publisher, else a plain one. rmw_zenoh Jazzy declares every
    subscription advanced; a volatile one without these options is a plain one."""
    if publisher["durability"] != TRANSIENT_LOCAL:
        return session.declare_subscriber(publisher["key"], callback)
    recovery = (zenoh.ext.RecoveryConfig(periodic_queries=None, heartbeat=True)
                if publisher["reliability"] == RELIABLE else None)
    return zenoh.ext.declare_advanced_subscriber(
        session, publisher["key"], callback, subscriber_detection=True, recovery=recovery,
        history=zenoh.ext.HistoryConfig(detect_late_publishers=True,
                                        max_samples=int(publisher["depth"])))


def gid(token: str) -> bytes:
    """rmw_zenoh's GID of an entity: XXH3-128 of its token, low 64 bits then high 64,
    each little-endian (the 128-bit value's little-endian bytes)."""
    return xxhash.xxh3_128_intdigest(token.encode()).to_bytes(16, "little")
