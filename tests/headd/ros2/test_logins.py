"""Issue 31, Done-when 2, with logins on (zenoh.users_file and operators): the daemon's
ROS 2 graph seen whole by an operator and a viewer alike, its /tf_static and
robot_description delivered to a
transient_local subscriber that comes 5 s after the start, and no user posing as the
daemon's node. The client side is rmw_zenoh's conventions only (tests/headd/ros2/rmw.py)."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import pytest
import zenoh
import zenoh.ext

from headd.daemon import Daemon
from headd.ros2 import messages
from headd.ros2.commands import entities as command_entities
from headd.ros2.output import TOPICS
from tests.headd.bus.test_access import guarded_daemon, login, start_router, status_through
from tests.headd.ros2 import rmw

USERS = ("operator", "viewer")
LATE_S = 5.0          # the subscriber comes this long after the daemon is ready
AT_ONCE_S = 2.0       # ... and has /tf_static within this (measured: a few ms)


@pytest.fixture(scope="module")
def ros2_guarded(tmp_path_factory) -> Iterator[tuple[Daemon, str, float]]:
    tmp = tmp_path_factory.mktemp("logins")
    daemon_run = guarded_daemon(tmp, ["operator"], ros2={"enabled": True})
    d, endpoint, _ = next(daemon_run)
    yield d, endpoint, time.monotonic()
    daemon_run.close()


def node_tokens(d: Daemon) -> set[str]:
    """The tokens the daemon declared for its node: the node's, each publisher's, and
    each service's and command topic's."""
    ros2 = d.state.ros2
    assert ros2 is not None
    pubs = list(ros2.publications.values())
    commands = command_entities(pubs[0].node, len(TOPICS) + 1).values()
    return {e.token() for e in (*pubs, *commands)} | {pubs[0].node.token()}


@pytest.mark.parametrize("user", USERS)
def test_every_logged_in_user_sees_every_token_of_the_node(ros2_guarded, user):
    d, endpoint, _ = ros2_guarded
    client = login(endpoint, user)
    try:
        seen = {key: set(client.tokens(key, timeout_s=3.0))
                for key in ("@ros2_lv/**", "@ros2_lv/0/**", "@ros2_lv/*/*/**")}
    finally:
        client.close()
    expected = node_tokens(d)
    assert len(expected) == 1 + len(d.state.ros2.publications) + 5    # 3 services, 2 topics
    for key, tokens in seen.items():
        assert tokens == expected, key
    nodes = [t for t in expected if t.split("/")[5] == "NN"]
    assert len(nodes) == 1 and nodes[0].split("/")[2] == d.bus.zid


LATCHED = ("/tf_static", "/headd/sim/robot_description")


@pytest.mark.parametrize("user", USERS)
def test_a_late_transient_local_subscriber_gets_the_latched_topics_at_once(ros2_guarded, user):
    """/tf_static and robot_description, each its one sample, from their history."""
    d, endpoint, ready = ros2_guarded
    time.sleep(max(0.0, ready + LATE_S - time.monotonic()))
    client = login(endpoint, user)
    got: dict[str, list[tuple[float, zenoh.Sample]]] = {topic: [] for topic in LATCHED}
    arrived = {topic: threading.Event() for topic in LATCHED}
    try:
        found = rmw.publishers(client.session)
        start = time.monotonic()

        def taker(topic: str):
            def take(sample: zenoh.Sample) -> None:
                got[topic].append((time.monotonic() - start, sample))
                arrived[topic].set()
            return take
        subscribers = []
        for topic in LATCHED:
            assert (found[topic]["durability"], found[topic]["depth"]) == (
                rmw.TRANSIENT_LOCAL, "1")
            subscribers.append(rmw.subscribe(client.session, found[topic], taker(topic)))
        for topic in LATCHED:
            assert arrived[topic].wait(AT_ONCE_S), f"no {topic} within {AT_ONCE_S} s"
        time.sleep(0.3)                 # ... and its one sample, not more
        for subscriber in subscribers:
            subscriber.undeclare()
    finally:
        client.close()
    assert time.monotonic() - ready >= LATE_S
    for topic in LATCHED:
        assert len(got[topic]) == 1, topic
        after_s, sample = got[topic][0]
        assert sample.attachment.to_bytes()[17:] == rmw.gid(found[topic]["token"])
        print(f"{user}: {topic} {after_s * 1000:.1f} ms after the subscriptions")
    tf_static = messages.decode(got["/tf_static"][0][1].payload.to_bytes(), messages.TF_MESSAGE)
    assert {t.child_frame_id for t in tf_static.transforms} == {
        "headd/sim/left_optical", "headd/sim/right_optical"}
    description = messages.decode(got["/headd/sim/robot_description"][0][1].payload.to_bytes(),
                                  messages.STRING)
    assert description.data.startswith("<?xml") and '<joint name="pan"' in description.data


def test_no_user_declares_a_token_or_a_history_under_the_daemons_node(ros2_guarded):
    d, endpoint, _ = ros2_guarded
    watcher, fakers = login(endpoint, "viewer"), [login(endpoint, u) for u in USERS]
    zid = d.bus.zid
    tf_static = rmw.publishers(watcher.session)["/tf_static"]
    fakes = []
    try:
        for n, faker in enumerate(fakers):
            for token in (f"@ros2_lv/0/{zid}/0/{90 + n}/MP/%/%headd%sim/headd/%fake/x/y/z",
                          f"@ros2_lv/0/{zid}/{n + 1}/{n + 1}/NN/%/%headd%sim/headd",
                          f"{tf_static['key']}/@adv/pub/{faker.session.info.zid()}/1/_"):
                fakes.append(faker.session.liveliness().declare_token(token))
            # A history for /tf_static of its own: its cache must reach no one.
            fake = fake_history(faker.session, tf_static["key"])
            fake.put(b"fake")
            fakes.append(fake)
        time.sleep(0.5)
        tokens = set(watcher.tokens("@ros2_lv/**", timeout_s=2.0))
        got = late_history(watcher.session, tf_static, 1.0)
    finally:
        for fake in fakes:
            fake.undeclare()
        for client in [watcher, *fakers]:
            client.close()
    assert tokens == node_tokens(d)
    assert len(got) == 1 and got[0] != b"fake"


def test_through_a_router_a_viewer_has_the_history_and_no_user_fakes_it(tmp_path):
    """A router that logs in to the daemon (its ACL from ``headd config router-acl``):
    a viewer's transient_local subscription through it has /tf_static, and a user's
    history of its own for /tf_static (a cache's queryable and token, under
    ``<key>/@adv/pub``, which ``**`` does not reach) reaches no one."""
    daemon_run = guarded_daemon(tmp_path, ["operator"], routers=["gateway"],
                                ros2={"enabled": True})
    _, endpoint, tmp = next(daemon_run)
    router, via = start_router(endpoint, tmp, "gateway")
    try:
        status_through(via, "operator", 10)
        faker, viewer = login(via, "operator"), login(via, "viewer")
        fake = None
        try:
            tf_static = rmw.publishers(viewer.session)["/tf_static"]
            fake = fake_history(faker.session, tf_static["key"])
            fake.put(b"fake")
            time.sleep(0.5)
            got = late_history(viewer.session, tf_static, 1.5)
        finally:
            if fake is not None:
                fake.undeclare()
            faker.close()
            viewer.close()
    finally:
        router.kill()
        router.wait()
        daemon_run.close()
    assert b"fake" not in got
    assert len(got) == 1
    message = messages.decode(got[0], messages.TF_MESSAGE)
    assert len(message.transforms) == 2


def fake_history(session, key: str):
    """A user's own transient_local publisher on ``key`` with a history of one sample
    (put by the caller), as a faker would declare one."""
    return zenoh.ext.declare_advanced_publisher(
        session, key, cache=zenoh.ext.CacheConfig(1), publisher_detection=True,
        sample_miss_detection=zenoh.ext.MissDetectionConfig(heartbeat=None,
                                                            sporadic_heartbeat=None))


def late_history(session, publisher: dict[str, str], wait_s: float) -> list[bytes]:
    """What a transient_local subscription to ``publisher`` declared now gets within
    ``wait_s``: the history it is given."""
    got: list[bytes] = []
    subscriber = rmw.subscribe(session, publisher, lambda s: got.append(s.payload.to_bytes()))
    time.sleep(wait_s)
    subscriber.undeclare()
    return got
