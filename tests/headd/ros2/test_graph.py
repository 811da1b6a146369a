"""rmw_zenoh's key expressions, tokens and attachment (headd.ros2.graph), against the
examples of rmw_zenoh's design document, and on a real Zenoh session found by a client
that knows only those conventions."""

from __future__ import annotations

import math
import struct
import threading
import time

import pytest
import zenoh

from headd.bus.session import BusSettings, open_session
from headd.drivers.interface import AxisState
from headd.ros2 import graph, messages
from tests.conftest import free_port

STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"


def test_tokens_and_key_are_those_of_rmw_zenohs_design_document():
    """The design document's talker and listener, verbatim."""
    listener = graph.Node(0, "aac3178e146ba6f1fc6e6a4085e77f21", 0, "/", "listener")
    assert listener.token() == "@ros2_lv/0/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
    talker = graph.Node(0, "8b20917502ee955ac4476e0266340d5c", 0, "/", "talker")
    pub = talker.publisher(10, "chatter", "std_msgs/msg/String", STRING_HASH, depth=7)
    assert pub.token() == (
        "@ros2_lv/0/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/"
        f"std_msgs::msg::dds_::String_/{STRING_HASH}/::,7:,:,:,,")
    assert pub.key() == f"0/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"


def test_a_namespaced_topic_keeps_its_inner_slashes_in_the_key_and_mangles_them_in_the_token():
    node = graph.Node(3, "1f", 0, "/headd/kiel", "headd")
    pub = node.publisher(1, "joint_states", messages.JOINT_STATE, "RIHS01_x")
    assert pub.topic == "/headd/kiel/joint_states"
    assert pub.key() == "3/headd/kiel/joint_states/sensor_msgs::msg::dds_::JointState_/RIHS01_x"
    assert "/%headd%kiel/headd/%headd%kiel%joint_states/" in pub.token()
    assert node.publisher(2, "/tf", messages.TF_MESSAGE, "h").key().startswith("3/tf/")


def test_attachment_is_33_bytes_sequence_timestamp_length_gid():
    gid = bytes(range(16))
    data = graph.attachment(7, 1_700_000_000_123_456_789, gid)
    assert len(data) == 33 and data[16] == 16
    assert struct.unpack_from("<q", data, 0)[0] == 7
    assert graph.read_attachment(data) == (7, 1_700_000_000_123_456_789, gid)
    with pytest.raises(ValueError, match="16 bytes"):
        graph.attachment(1, 0, b"short")


@pytest.mark.parametrize("bad", ["JointState", "sensor_msgs/JointState", "a/b/c/d", "a/xyz/B",
                                 "nav2_msgs/action/NavigateToPose"])
def test_a_malformed_type_name_is_refused_naming_it(bad):
    with pytest.raises(ValueError, match="expected <package>/msg/<Name>"):
        graph.dds_type_name(bad)


def test_a_service_and_a_subscription_are_declared_as_rmw_zenoh_declares_them():
    """rmw_zenoh's ServiceData: the service's type less ``Request_``/``Response_`` and its
    own hash in the key and the ``SS`` token; a subscription's ``MS`` token is a
    publisher's but for its kind. A message type is no service's, nor the reverse."""
    node = graph.Node(0, "abc", 0, "/headd/kiel", "headd")
    srv = node.service(12, "home", "std_srvs/srv/Trigger", "RIHS01_x")
    assert srv.key() == "0/headd/kiel/home/std_srvs::srv::dds_::Trigger_/RIHS01_x"
    assert srv.token().startswith("@ros2_lv/0/abc/0/12/SS/%/%headd%kiel/headd/"
                                  "%headd%kiel%home/std_srvs::srv::dds_::Trigger_/RIHS01_x/")
    sub = node.subscription(13, "look_at", messages.POINT_STAMPED, "h")
    assert sub.token().split("/")[5] == "MS" and sub.key().startswith("0/headd/kiel/look_at/")
    with pytest.raises(ValueError, match="a service's type"):
        node.service(14, "x", messages.JOINT_STATE, "h")
    with pytest.raises(ValueError, match="a message type"):
        node.publisher(14, "x", "std_srvs/srv/Trigger", "h")


@pytest.mark.parametrize("bad", ["headd", "/headd//kiel", "/1head", "/he-ad", "/headd/"])
def test_a_malformed_namespace_is_refused_naming_it(bad):
    with pytest.raises(ValueError, match="absolute ROS name"):
        graph.check_name("namespace", bad)
    graph.check_name("namespace", "/headd/kiel_2")
    graph.check_name("namespace", "/")


def _parse_publisher_token(token: str) -> dict[str, str]:
    """What a ROS graph tool reads off an MP token (rmw_zenoh's chunk order), written here
    from the convention alone."""
    chunks = token.split("/")
    assert chunks[0] == "@ros2_lv" and chunks[5] == "MP"
    return {"domain": chunks[1], "namespace": chunks[7].replace("%", "/"), "node": chunks[8],
            "topic": chunks[9].replace("%", "/"), "type": chunks[10], "hash": chunks[11]}


def test_a_client_that_knows_only_rmw_zenoh_finds_the_publisher_and_decodes_its_joints():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    server = open_session(BusSettings(mode="peer", listen=(endpoint,)))
    client = open_session(BusSettings(mode="client", connect=(endpoint,)))
    try:
        node = graph.Node(0, str(server.zid()), 0, "/headd/kiel", "headd")
        pub = node.publisher(1, "joint_states", messages.JOINT_STATE,
                             messages.type_hash(messages.JOINT_STATE))
        tokens = [server.liveliness().declare_token(t) for t in (node.token(), pub.token())]
        publisher = server.declare_publisher(pub.key())
        found = [str(r.ok.key_expr) for r in client.liveliness().get("@ros2_lv/0/**",
                                                                      timeout=5.0) if r.ok]
        assert node.token() in found
        (token,) = [t for t in found if "/MP/" in t]
        seen = _parse_publisher_token(token)
        assert seen["node"] == "headd" and seen["topic"] == "/headd/kiel/joint_states"
        key = f"{seen['domain']}/{seen['topic'].strip('/')}/{seen['type']}/{seen['hash']}"
        got: list[zenoh.Sample] = []
        arrived = threading.Event()

        def take(sample: zenoh.Sample) -> None:
            got.append(sample)
            arrived.set()
        subscriber = client.declare_subscriber(key, take)
        states = {name: AxisState(deg, -deg / 2, True, True, True)
                  for name, deg in (("pan", 10.25), ("tilt", -5.5), ("left_vergence", 3.125),
                                    ("right_vergence", 2.0))}
        deadline = time.monotonic() + 5.0
        sequence = 0
        while not arrived.is_set() and time.monotonic() < deadline:
            sequence += 1
            publisher.put(messages.joint_state(states, time.time()),
                          attachment=graph.attachment(sequence, time.time_ns(), pub.gid()))
            arrived.wait(0.05)
        assert got, "no JointState arrived"
        sample = got[0]
        msg = messages.decode(sample.payload.to_bytes(), "sensor_msgs/msg/JointState")
        assert list(msg.name) == list(states)
        for name, position, velocity in zip(msg.name, msg.position, msg.velocity, strict=True):
            assert position == pytest.approx(math.radians(states[name].position_deg), abs=1e-12)
            assert velocity == pytest.approx(math.radians(states[name].velocity_deg_s),
                                             abs=1e-12)
        seq, stamp_ns, gid = graph.read_attachment(sample.attachment.to_bytes())
        assert 1 <= seq <= sequence and gid == pub.gid()
        assert abs(stamp_ns - time.time_ns()) < 10e9
        subscriber.undeclare()
        for token_ in tokens:
            token_.undeclare()
    finally:
        client.close()
        server.close()
