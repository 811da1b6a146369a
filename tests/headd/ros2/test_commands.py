"""Issue 31, item 4 and Done-when 1: commands from ROS 2. A client that knows only
rmw_zenoh's conventions — the graph's liveliness tokens, the keys, the 33-byte
attachment, CDR (written by hand for Trigger, rosbags' for the messages) — finds the
services ``home``, ``stop`` and ``explore`` by their ``SS`` tokens and calls them, and the
topics ``look_at`` and ``joint_command`` by their ``MS`` tokens and publishes on them,
against a daemon on the simulator; with logins on, a non-operator's calls and messages
are refused, nothing moving."""

from __future__ import annotations

import json
import math
import os
import struct
import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest
import zenoh

from headd.config import parse_config
from headd.daemon import Daemon
from tests.conftest import free_port
from tests.headd.ros2 import rmw

# rosidl's generated hash of std_srvs/srv/Trigger (Jazzy's std_srvs, as generated into
# trigger__description.c): what rmw_zenoh puts in a service's key and token.
TRIGGER_HASH = "RIHS01_eeff2cd6fa5ad9d27cdf4dec64818317839b62f212a91e6b5304b634b2062c5f"
TRIGGER_TYPE = "std_srvs::srv::dds_::Trigger_"
USERS = "operator:op-secret\nviewer:view-secret\n"


def start_daemon(endpoint: str, **zenoh_section) -> tuple[Daemon, threading.Thread]:
    config = parse_config({"zenoh": {"listen": [endpoint], **zenoh_section},
                           "daemon": {"explore_on_start": False},
                           "ros2": {"enabled": True, "image_rate_hz": 0.0}})
    daemon = Daemon(config)
    thread = threading.Thread(target=daemon.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 60
    while not daemon.ready.wait(timeout=0.1):
        assert thread.is_alive() and time.monotonic() < deadline, daemon.error
    return daemon, thread


def client_session(endpoint: str, user: str = "", password: str = "") -> zenoh.Session:
    """A ROS 2 client's session, as rmw_zenoh opens one (here: a client of the daemon's
    endpoint, no multicast scouting)."""
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"client"')
    cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    if user:
        cfg.insert_json5("transport/auth/usrpwd", json.dumps({"user": user,
                                                              "password": password}))
    return zenoh.open(cfg)


@pytest.fixture(scope="module")
def ros_daemon() -> Iterator[tuple[Daemon, zenoh.Session]]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    daemon, thread = start_daemon(endpoint)
    session = client_session(endpoint)
    yield daemon, session
    session.close()
    daemon.shutdown()
    thread.join(timeout=10)


# ---- what the client knows: rmw_zenoh's conventions, written out here -------------------
def entities(session: zenoh.Session) -> dict[tuple[str, str], tuple[str, str]]:
    """(kind, fully qualified name) -> (data key, type) of every entity's token:
    ``@ros2_lv/<domain>/<zid>/<nid>/<id>/<kind>/<enclave>/<ns>/<node>/<name>/<type>/
    <hash>/<qos>``, each name's ``/`` as ``%``."""
    found = {}
    for reply in session.liveliness().get("@ros2_lv/0/**", timeout=5.0):
        if reply.ok is None:
            continue
        chunks = str(reply.ok.key_expr).split("/")
        if chunks[5] in ("MP", "MS", "SS"):
            name = chunks[9].replace("%", "/")
            found[chunks[5], name] = (f"{chunks[1]}/{name.strip('/')}/{chunks[10]}/"
                                      f"{chunks[11]}", chunks[10])
    return found


def request_attachment(sequence: int, gid: bytes) -> bytes:
    """rmw_zenoh's: sequence number, source timestamp (int64 LE), 16 as one LEB128 byte,
    the client's GID."""
    return struct.pack("<qqB", sequence, time.time_ns(), 16) + gid


TRIGGER_REQUEST = bytes([0, 1, 0, 0, 0])   # CDR LE header; the empty struct's one uint8


def trigger_response(data: bytes) -> tuple[bool, str]:
    """A CDR ``Trigger_Response``: bool ``success``, then (aligned to 4) the string
    ``message``'s length with its NUL and its bytes."""
    assert data[:2] == b"\x00\x01", data[:4]
    success = data[4] != 0
    (length,) = struct.unpack_from("<I", data, 8)
    return success, data[12:12 + length - 1].decode()


class ServiceClient:
    """A client of one service: each call a query with its attachment; the reply's
    attachment must carry the call's sequence number and this client's GID."""

    def __init__(self, session: zenoh.Session, key: str) -> None:
        self.session, self.key = session, key
        self.gid = os.urandom(16)
        self.sequence = 0

    def call(self, timeout_s: float = 30.0) -> tuple[bool, str] | None:
        """(success, message), or None if no reply came."""
        self.sequence += 1
        for reply in self.session.get(self.key, payload=TRIGGER_REQUEST,
                                       attachment=request_attachment(self.sequence, self.gid),
                                       target=zenoh.QueryTarget.ALL_COMPLETE,
                                       timeout=timeout_s):
            if reply.ok is None:
                continue
            att = reply.ok.attachment.to_bytes()
            sequence, _stamp = struct.unpack_from("<qq", att)
            assert (sequence, att[16], att[17:]) == (self.sequence, 16, self.gid)
            return trigger_response(reply.ok.payload.to_bytes())
        return None


def typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def point_stamped(frame: str, xyz: tuple[float, float, float]) -> bytes:
    store = typestore()
    t = store.types
    msg = t["geometry_msgs/msg/PointStamped"](
        header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=0,
                                                                                 nanosec=0),
                                        frame_id=frame),
        point=t["geometry_msgs/msg/Point"](x=xyz[0], y=xyz[1], z=xyz[2]))
    return bytes(store.serialize_cdr(msg, "geometry_msgs/msg/PointStamped"))


def joint_state(names: list[str], positions: list[float], velocities: list[float] = ()
                ) -> bytes:
    store = typestore()
    t = store.types
    msg = t["sensor_msgs/msg/JointState"](
        header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=0,
                                                                                 nanosec=0),
                                        frame_id=""),
        name=list(names), position=np.array(positions, np.float64),
        velocity=np.array(velocities, np.float64), effort=np.zeros(0, np.float64))
    return bytes(store.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


def decode(data: bytes, ros_type: str):
    return typestore().deserialize_cdr(data, ros_type)


class Latest:
    """The samples of one key as they come (``latched``: of a transient_local topic, its
    history too, subscribed to as a ROS 2 node does)."""

    def __init__(self, session: zenoh.Session, key: str, latched: bool = False) -> None:
        self.samples: list[tuple[float, bytes]] = []
        self.lock = threading.Lock()
        if latched:
            publisher = next(p for p in rmw.publishers(session).values() if p["key"] == key)
            self.subscriber = rmw.subscribe(session, publisher, self._take)
        else:
            self.subscriber = session.declare_subscriber(key, self._take)

    def _take(self, sample: zenoh.Sample) -> None:
        with self.lock:
            self.samples.append((time.monotonic(), sample.payload.to_bytes()))

    def since(self, t0: float) -> list[bytes]:
        with self.lock:
            return [data for t, data in self.samples if t >= t0]

    def close(self) -> None:
        self.subscriber.undeclare()


def publisher_attachment(sequence: int) -> bytes:
    return request_attachment(sequence, b"\x01" * 16)


# ---- the daemon's side, as the tests check it ---------------------------------------------
def true_axes(d: Daemon) -> dict[str, tuple[float, bool, float]]:
    """Each simulated axis: where it is [deg], whether it moves, and its target."""
    head = d.motion.head
    with head.lock:
        head.update()
        return {n: (a.actual / a.spec.counts_per_deg, a.moving, a.target)
                for n, a in head.by_name.items()}


def wait_idle(d: Daemon, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while d.current is not None or d.mode.value != "idle" or any(
            moving for _, moving, _ in true_axes(d).values()):
        assert time.monotonic() < deadline, f"not idle: {d.mode.value}"
        time.sleep(0.02)


# ---- the tests ----------------------------------------------------------------------------
def test_the_services_and_topics_are_found_by_their_tokens(ros_daemon):
    _, session = ros_daemon
    found = entities(session)
    for name in ("home", "stop", "explore"):
        key, ros_type = found["SS", f"/headd/sim/{name}"]
        assert ros_type == TRIGGER_TYPE
        assert key == f"0/headd/sim/{name}/{TRIGGER_TYPE}/{TRIGGER_HASH}"
    assert found["MS", "/headd/sim/look_at"][1] == "geometry_msgs::msg::dds_::PointStamped_"
    assert found["MS", "/headd/sim/joint_command"][1] == "sensor_msgs::msg::dds_::JointState_"


def test_a_joint_command_moves_the_axes_and_joint_states_show_it(ros_daemon):
    d, session = ros_daemon
    wait_idle(d)
    found = entities(session)
    command_key = found["MS", "/headd/sim/joint_command"][0]
    states = Latest(session, found["MP", "/headd/sim/joint_states"][0])
    try:
        target = {"pan": math.radians(12.0), "tilt": math.radians(-4.0)}
        t0 = time.monotonic()
        session.put(command_key, joint_state(list(target), list(target.values())),
                    attachment=publisher_attachment(1))
        deadline = time.monotonic() + 15
        while True:
            seen = [decode(s, "sensor_msgs/msg/JointState") for s in states.since(t0)]
            at = [dict(zip(m.name, m.position, strict=True)) for m in seen]
            if any(all(abs(a[n] - v) < math.radians(0.01) for n, v in target.items())
                   for a in at):
                break
            assert time.monotonic() < deadline, f"joint_states never reached {target}: {at[-1:]}"
            time.sleep(0.05)
    finally:
        states.close()
    axes = true_axes(d)
    assert axes["pan"][0] == pytest.approx(12.0, abs=0.01)
    assert axes["tilt"][0] == pytest.approx(-4.0, abs=0.01)


def test_a_joint_commands_velocity_is_its_speed(ros_daemon):
    """pan sent 40 deg at 30 deg/s (of its configured 90): joint_states' pan velocity
    peaks at 30 deg/s, no more."""
    d, session = ros_daemon
    wait_idle(d)
    found = entities(session)
    start = true_axes(d)["pan"][0]
    states = Latest(session, found["MP", "/headd/sim/joint_states"][0])
    try:
        t0 = time.monotonic()
        session.put(found["MS", "/headd/sim/joint_command"][0],
                    joint_state(["pan"], [math.radians(start - 40.0)], [math.radians(30.0)]),
                    attachment=publisher_attachment(4))
        deadline = time.monotonic() + 15
        while abs(true_axes(d)["pan"][0] - (start - 40.0)) > 0.01:
            assert time.monotonic() < deadline, "pan never got there"
            time.sleep(0.02)
        seen = [decode(s, "sensor_msgs/msg/JointState") for s in states.since(t0)]
    finally:
        states.close()
    peak = max(abs(math.degrees(dict(zip(m.name, m.velocity, strict=True))["pan"]))
               for m in seen)
    assert peak == pytest.approx(30.0, rel=0.05), f"pan's speed peaked at {peak:.2f} deg/s"
    wait_idle(d)


def test_home_homes_the_head(ros_daemon):
    d, session = ros_daemon
    wait_idle(d)
    found = entities(session)
    session.put(found["MS", "/headd/sim/joint_command"][0],
                joint_state(["pan"], [math.radians(20.0)]), attachment=publisher_attachment(2))
    deadline = time.monotonic() + 15
    while abs(true_axes(d)["pan"][0] - 20.0) > 0.01:
        assert time.monotonic() < deadline, "pan never went to 20"
        time.sleep(0.02)
    wait_idle(d)
    success, message = ServiceClient(session, found["SS", "/headd/sim/home"][0]).call()
    assert success, message
    assert message.startswith("homed: pan 0.000"), message
    states = d.motion.read_state()
    assert all(s.homed and s.in_position for s in states.values())
    assert true_axes(d)["pan"][0] == pytest.approx(0.0, abs=0.01)


def test_explore_then_stop_stops_within_0_3_s(ros_daemon):
    d, session = ros_daemon
    wait_idle(d)
    found = entities(session)
    success, message = ServiceClient(session, found["SS", "/headd/sim/explore"][0]).call()
    assert success and message.startswith("exploring (job "), message
    deadline = time.monotonic() + 20
    while not any(moving for _, moving, _ in true_axes(d).values()):
        assert time.monotonic() < deadline, "the exploration never moved the head"
        time.sleep(0.01)
    assert d.mode.value == "exploring"
    stop = ServiceClient(session, found["SS", "/headd/sim/stop"][0])
    t0 = time.monotonic()
    reply = stop.call(timeout_s=10)
    answered_s = time.monotonic() - t0
    assert reply is not None and reply[0], reply
    assert reply[1].startswith("stopped (was exploring)"), reply
    assert answered_s < 0.3, f"the stop was answered after {answered_s:.3f} s"
    while any(moving for _, moving, _ in true_axes(d).values()):
        assert time.monotonic() - t0 < 1.5, "an axis still moves 1.5 s after the stop"
        time.sleep(0.005)
    rest_s = time.monotonic() - t0
    print(f"stop: answered after {answered_s * 1e3:.1f} ms, every axis at rest after "
          f"{rest_s * 1e3:.1f} ms")
    held = true_axes(d)
    time.sleep(0.5)
    assert {n: round(a[0], 3) for n, a in true_axes(d).items()} == {
        n: round(a[0], 3) for n, a in held.items()}
    wait_idle(d)


@pytest.mark.parametrize("frame", ["headd/sim/base", "headd/sim/right_optical"])
def test_look_at_fixates_the_point_and_depth_point_gives_it(ros_daemon, frame):
    """The right camera (the one a fixation aims) turns to look through the point asked
    for, and the depth point comes out on that line of sight (where the scene is), all
    as the client's /tf tells it."""
    d, session = ros_daemon
    wait_idle(d)
    found = entities(session)
    started = time.monotonic()
    points = Latest(session, found["MP", "/headd/sim/depth_point"][0])
    tf = Latest(session, found["MP", "/tf"][0])
    tf_static = Latest(session, found["MP", "/tf_static"][0], latched=True)
    try:
        while not (tf.since(0) and tf_static.since(0)):
            assert time.monotonic() - started < 5.0, "no /tf or no /tf_static"
            time.sleep(0.02)
        # 0.1 m left of and 0.05 m above base's x axis / the optical axis, 1.2 m off.
        xyz = (1.2, 0.1, 0.05) if frame.endswith("base") else (-0.1, -0.05, 1.2)
        asked = in_base(tf.since(0)[-1], tf_static.since(0)[-1], frame, xyz)
        t0 = time.monotonic()
        session.put(found["MS", "/headd/sim/look_at"][0], point_stamped(frame, xyz),
                    attachment=publisher_attachment(3))
        while not points.since(t0):
            assert time.monotonic() - t0 < 3.0, "no depth_point within 3 s of the look_at"
            time.sleep(0.01)
        fixated_s = time.monotonic() - t0
        point = decode(points.since(t0)[0], "geometry_msgs/msg/PointStamped")
        time.sleep(0.2)
        # Where the right camera is and looks, at the fixation's end.
        optical = "headd/sim/right_optical"
        centre = in_base(tf.since(0)[-1], tf_static.since(0)[-1], optical, (0.0, 0.0, 0.0))
        axis = in_base(tf.since(0)[-1], tf_static.since(0)[-1], optical, (0.0, 0.0, 1.0))
    finally:
        for s in (points, tf, tf_static):
            s.close()
    print(f"look_at in {frame}: depth_point {fixated_s:.2f} s after it")
    assert point.header.frame_id == "headd/sim/base"
    got = np.array([point.point.x, point.point.y, point.point.z])
    assert angle_deg(axis - centre, asked - centre) < 0.3, "the right camera looks elsewhere"
    assert angle_deg(got - centre, asked - centre) < 0.3, "the depth point is off that line"
    wait_idle(d)


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    cos = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
    return math.degrees(math.acos(max(-1.0, min(1.0, cos))))


def quaternion_matrix(q) -> np.ndarray:
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def in_base(tf: bytes, tf_static: bytes, frame: str, xyz: tuple[float, float, float]
            ) -> np.ndarray:
    """A point of ``frame`` in base [m], through the client's /tf."""
    parents = {}
    for data in (tf, tf_static):
        for t in decode(data, "tf2_msgs/msg/TFMessage").transforms:
            v = t.transform.translation
            parents[t.child_frame_id] = (t.header.frame_id,
                                         quaternion_matrix(t.transform.rotation),
                                         np.array([v.x, v.y, v.z]))
    p = np.array(xyz, float)
    while frame != "headd/sim/base":
        frame, rotation, translation = parents[frame]
        p = rotation @ p + translation
    return p


BAD_INPUTS = [
    ("look_at", lambda: point_stamped("map", (1.0, 0.0, 0.0)),
     "frame 'map' is not one headd publishes on /tf"),
    ("look_at", lambda: point_stamped("headd/sim/base", (1.0, math.nan, 0.0)),
     "is not finite"),
    ("look_at", lambda: point_stamped("headd/sim/base", (-1.0, 0.0, 0.0)),
     "outside what the head can reach"),
    ("joint_command", lambda: joint_state(["pan", "elbow"], [0.1, 0.2]),
     "unknown axis 'elbow'"),
    ("joint_command", lambda: joint_state(["pan"], [math.nan]), "axes.pan must be finite"),
    ("joint_command", lambda: joint_state(["pan"], [math.radians(500.0)]),
     "soft limit"),
    ("joint_command", lambda: joint_state(["pan", "tilt"], [0.1]), "give a position for each"),
    ("joint_command", lambda: joint_state(["pan"], [0.1], [100.0]), "velocity of pan"),
    ("joint_command", lambda: b"\x00\x01\x00\x00\xff", "not a sensor_msgs/msg/JointState"),
]


@pytest.mark.parametrize(("topic", "payload", "said"), BAD_INPUTS)
def test_bad_input_is_logged_with_what_was_wrong_and_nothing_moves(ros_daemon, caplog, topic,
                                                                   payload, said):
    d, session = ros_daemon
    wait_idle(d)
    before = true_axes(d)
    key = entities(session)["MS", f"/headd/sim/{topic}"][0]
    with caplog.at_level("WARNING", logger="headd.ros2.commands"):
        session.put(key, payload(), attachment=publisher_attachment(9))
        deadline = time.monotonic() + 5
        while not any(said in r.getMessage() for r in caplog.records):
            assert time.monotonic() < deadline, [r.getMessage() for r in caplog.records]
            time.sleep(0.02)
    line = next(r.getMessage() for r in caplog.records if said in r.getMessage())
    assert line.startswith(f"ROS 2 {topic} refused: ") and "\n" not in line
    time.sleep(0.2)
    assert true_axes(d) == before and d.current is None


def test_the_trigger_types_hash_as_rosidl_generates_them():
    """Jazzy's generated hashes (trigger__description.c): the event's depends on
    ServiceEventInfo's char[16] hashed as uint8[16], as rosidl has it."""
    from headd.ros2 import messages

    assert messages.type_hash("std_srvs/srv/Trigger") == TRIGGER_HASH
    assert messages.type_hash("std_srvs/srv/Trigger_Event") == (
        "RIHS01_ec4a1d26b0575e61906890342aba9523a2360e9845857c5590fa6e23bc39e1c2")
    assert messages.type_hash("std_srvs/srv/Trigger_Response") == (
        "RIHS01_2d946c21e2fc3f1e9ca6986a8191d85fcc70097a8bb7771a053564bc47009cdf")


def test_a_request_without_rmw_zenohs_attachment_is_refused(ros_daemon):
    d, session = ros_daemon
    wait_idle(d)
    key = entities(session)["SS", "/headd/sim/home"][0]
    replies = [r for r in session.get(key, payload=TRIGGER_REQUEST, timeout=5.0)
               if r.ok is not None]
    assert len(replies) == 1
    success, message = trigger_response(replies[0].ok.payload.to_bytes())
    assert not success and "no rmw_zenoh attachment" in message
    assert d.current is None


def test_a_wildcard_query_runs_no_service_but_the_stop(ros_daemon):
    """home and explore run only on their exact keys; a stop is taken however it is asked
    for (it only halts the head, and must never be held up)."""
    d, session = ros_daemon
    wait_idle(d)
    before = true_axes(d)
    replies = {str(r.ok.key_expr).split("/")[3]: trigger_response(r.ok.payload.to_bytes())
               for r in session.get("0/headd/sim/*/" + TRIGGER_TYPE + "/" + TRIGGER_HASH,
                                    payload=TRIGGER_REQUEST,
                                    attachment=request_attachment(1, os.urandom(16)),
                                    timeout=5.0) if r.ok is not None}
    assert set(replies) == {"home", "explore", "stop"}
    for name in ("home", "explore"):
        assert replies[name][0] is False and "no wildcards" in replies[name][1], replies
    assert replies["stop"] == (True, "stopped (was idle)"), replies
    time.sleep(0.2)
    assert true_axes(d) == before and d.current is None


def test_a_stop_without_rmw_zenohs_attachment_is_still_taken(ros_daemon):
    d, session = ros_daemon
    wait_idle(d)
    key = entities(session)["SS", "/headd/sim/stop"][0]
    replies = [trigger_response(r.ok.payload.to_bytes())
               for r in session.get(key, payload=TRIGGER_REQUEST, timeout=5.0)
               if r.ok is not None]
    assert replies == [(True, "stopped (was idle)")]


@pytest.fixture
def guarded(tmp_path) -> Iterator[tuple[Daemon, str]]:
    users = tmp_path / "users.txt"
    users.write_text(USERS)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    daemon, thread = start_daemon(endpoint, users_file=str(users), operators=["operator"])
    try:
        yield daemon, endpoint
    finally:
        daemon.shutdown()
        thread.join(timeout=10)


def test_a_viewer_is_refused_and_nothing_moves_an_operator_is_served(guarded):
    d, endpoint = guarded
    wait_idle(d)
    viewer = client_session(endpoint, "viewer", "view-secret")
    operator = client_session(endpoint, "operator", "op-secret")
    try:
        keys = {f"{kind} {name.rsplit('/', 1)[1]}": key
                for (kind, name), (key, _) in entities(operator).items()}
        before = true_axes(d)
        for name in ("home", "explore", "stop"):
            assert ServiceClient(viewer, keys[f"SS {name}"]).call(timeout_s=2.0) is None
        viewer.put(keys["MS joint_command"], joint_state(["pan"], [0.3]),
                   attachment=publisher_attachment(1))
        viewer.put(keys["MS look_at"], point_stamped("headd/sim/base", (1.0, 0.3, 0.0)),
                   attachment=publisher_attachment(1))
        time.sleep(0.5)
        assert true_axes(d) == before
        assert d.current is None and not d.cancel.is_set()
        assert (d.bus.commands, d.bus.refused) == (0, 0)       # none reached the daemon
        # The operator's go through.
        operator.put(keys["MS joint_command"], joint_state(["pan"], [math.radians(5.0)]),
                     attachment=publisher_attachment(1))
        deadline = time.monotonic() + 15
        while abs(true_axes(d)["pan"][0] - 5.0) > 0.01:
            assert time.monotonic() < deadline, "the operator's joint_command did not move pan"
            time.sleep(0.02)
        wait_idle(d)
        success, message = ServiceClient(operator, keys["SS home"]).call()
        assert success and message.startswith("homed"), message
    finally:
        viewer.close()
        operator.close()
