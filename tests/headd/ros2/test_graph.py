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
from headd.ros2.output import TOPICS
from tests.conftest import free_port

STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"


# rmw_zenoh Jazzy's defaults (qos.cpp, 0.2.x since March 2025) and rmw's enum values and
# infinite duration: what an empty field of a token's QoS chunk reads as.
JAZZY_DEFAULTS = {"reliability": "1", "durability": "2", "history": "1", "depth": "42",
                  "deadline_s": "9223372036", "deadline_ns": "854775807",
                  "lifespan_s": "9223372036", "lifespan_ns": "854775807",
                  "liveliness": "1", "lease_s": "9223372036", "lease_ns": "854775807"}


def read_qos(chunk: str, defaults: dict[str, str] | None = None) -> dict[str, str]:
    """A token's QoS chunk as rmw_zenoh's keyexpr_to_qos reads it (liveliness_utils.cpp),
    written here from its source: ``rel:dur:hist,depth:dl_s,dl_ns:ls_s,ls_ns:live,l_s,l_ns``,
    an empty field taken from ``defaults`` (kept empty without)."""
    rel, dur, hist, deadline, lifespan, live = chunk.split(":")
    values = [rel, dur, *hist.split(","), *deadline.split(","), *lifespan.split(","),
              *live.split(",")]
    assert len(values) == len(JAZZY_DEFAULTS), chunk
    return {name: value or (defaults or {}).get(name, "")
            for name, value in zip(JAZZY_DEFAULTS, values, strict=True)}


def test_tokens_and_key_are_those_of_rmw_zenohs_design_document():
    """The design document's talker and listener, verbatim but for the talker's QoS,
    which headd writes whole: the same profile as the document's, read as rmw_zenoh
    Jazzy reads it."""
    listener = graph.Node(0, "aac3178e146ba6f1fc6e6a4085e77f21", 0, "/", "listener")
    assert listener.token() == "@ros2_lv/0/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
    talker = graph.Node(0, "8b20917502ee955ac4476e0266340d5c", 0, "/", "talker")
    pub = talker.publisher(10, "chatter", "std_msgs/msg/String", STRING_HASH,
                           graph.reliable(7))
    head, qos = pub.token().rsplit("/", 1)
    assert head == ("@ros2_lv/0/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/"
                    f"std_msgs::msg::dds_::String_/{STRING_HASH}")
    assert read_qos(qos) == read_qos("::,7:,:,:,,", JAZZY_DEFAULTS)
    assert pub.key() == f"0/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"


@pytest.mark.parametrize(("qos", "expected"), [
    # A tf2 static broadcaster's: transient_local, keep last 1 (issue 31: ":1:,1:,:,:,,").
    (graph.LATCHED, {"reliability": "1", "durability": "1", "depth": "1"}),
    # rmw_qos_profile_sensor_data: best effort, volatile, keep last 5.
    (graph.SENSOR_DATA, {"reliability": "2", "durability": "2", "depth": "5"}),
    (graph.reliable(100), {"reliability": "1", "durability": "2", "depth": "100"})])
def test_every_qos_field_is_written(qos, expected):
    """No field is left to the reader's default (rmw_zenoh Jazzy's durability default
    changed from transient_local to volatile in March 2025)."""
    fields = read_qos(qos.chunk())
    assert all(fields.values()), fields
    assert fields == {**JAZZY_DEFAULTS, **expected}


# XXH3-128 of these inputs, (low 64 bits, high 64 bits), from xxHash's reference
# (XXH3_128bits of "" and "abc", as xxHash's sanity checks give them).
XXHASH_VECTORS = [(b"", 0x6001C324468D497F, 0x99AA06D3014798D8),
                  (b"abc", 0x78AF5F94892F3950, 0x06B05AB6733A6185)]


@pytest.mark.parametrize(("data", "low", "high"), XXHASH_VECTORS)
def test_a_gid_is_xxh3_128_low_64_bits_then_high_each_little_endian(data, low, high):
    """rmw_zenoh's layout (liveliness_utils.cpp: memcpy of low64, then of high64)."""
    assert graph.gid_of(data.decode()) == low.to_bytes(8, "little") + high.to_bytes(8, "little")


# Tokens and their GIDs as rmw_zenoh computes them: rmw_zenoh_cpp Jazzy 0.2.10's own
# simplified_xxhash3.cpp, compiled with Entity::Entity's two memcpy calls, run on each
# token (a node's, 70 bytes; publishers' of 184, 258 and 294 bytes: each of XXH3's
# code paths for 17-128, 129-240 and longer inputs).
ZID = "8b20917502ee955ac4476e0266340d5c"
JAZZY_INF = "9223372036,854775807"
RMW_ZENOH_GIDS = [
    (f"@ros2_lv/0/{ZID}/0/10/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/"
     f"{STRING_HASH}/::,7:,:,:,,", "eb85fa883b7846dc448a4501890ad062"),
    (f"@ros2_lv/0/{ZID}/0/0/NN/%/%headd%kiel/headd", "93745bc1c761a301883b7a03779509f9"),
    (f"@ros2_lv/0/{ZID}/0/1/MP/%/%headd%kiel/headd/%headd%kiel%joint_states/"
     "sensor_msgs::msg::dds_::JointState_/"
     "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e/"
     f"1:2:1,10:{JAZZY_INF}:{JAZZY_INF}:1,{JAZZY_INF}", "c6b59fda695679627086962c03841e52"),
    (f"@ros2_lv/0/{ZID}/0/3/MP/%/%headd%kiel/headd/%tf_static/"
     "tf2_msgs::msg::dds_::TFMessage_/"
     "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087/"
     f"1:1:1,1:{JAZZY_INF}:{JAZZY_INF}:1,{JAZZY_INF}", "caf653b30e3fa25c54c789d52d9478e7"),
    (f"@ros2_lv/0/{ZID}/0/6/MP/%/%headd%kiel/headd/%headd%kiel%left%image_raw%compressed/"
     "sensor_msgs::msg::dds_::CompressedImage_/"
     "RIHS01_15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a/"
     f"2:2:1,5:{JAZZY_INF}:{JAZZY_INF}:1,{JAZZY_INF}", "1b63d253274efd105de40333e17adc41")]


@pytest.mark.parametrize(("token", "gid"), RMW_ZENOH_GIDS)
def test_a_gid_is_the_one_rmw_zenoh_computes_from_the_token(token, gid):
    assert graph.gid_of(token).hex() == gid


def test_headds_tokens_are_those_of_the_vectors():
    """The vectors' headd tokens are those headd declares (so their GIDs are the ones it
    sends)."""
    node = graph.Node(0, ZID, 0, "/headd/kiel", "headd")
    tokens = [node.token()]
    for entity_id, name in ((1, "joint_states"), (3, "tf_static"), (6, "left_image")):
        topic, ros_type, qos = TOPICS[name]
        tokens.append(node.publisher(entity_id, topic, ros_type, messages.type_hash(ros_type),
                                     qos).token())
    assert tokens == [token for token, _ in RMW_ZENOH_GIDS[1:]]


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
