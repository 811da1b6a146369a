"""Issue 18, Done-when 1: a daemon with [ros2] enabled, seen by a Zenoh client that knows
only rmw_zenoh's conventions (its tokens parsed here, not with headd.ros2.graph) and
decodes with a CDR reader (rosbags'): the joints equal the JSON state's, the depth point
the JSON depth point's, /tf gives the camera frames of those joints, the images decode to
the camera's size."""

from __future__ import annotations

import json
import math
import threading
import time
from collections import defaultdict
from collections.abc import Iterator

import cv2
import numpy as np
import pytest
import zenoh

from headd.bus import Client
from headd.bus.session import BusSettings, open_session
from headd.config import parse_config
from headd.daemon import Daemon
from headd.drivers.kinematics import camera_poses
from tests.conftest import free_port
from tests.headd.ros2 import rmw

HEAD = "sim"
NAMESPACE = f"/headd/{HEAD}"


def start(endpoint: str) -> tuple[Daemon, threading.Thread]:
    config = parse_config({"zenoh": {"listen": [endpoint]},
                           "daemon": {"explore_on_start": False},
                           "ros2": {"enabled": True, "image_rate_hz": 5.0}})
    daemon = Daemon(config)
    thread = threading.Thread(target=daemon.run, daemon=True)
    thread.start()
    assert daemon.ready.wait(timeout=60), daemon.error
    return daemon, thread


@pytest.fixture(scope="module")
def ros_daemon() -> Iterator[tuple[Daemon, str]]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    daemon, thread = start(endpoint)
    yield daemon, endpoint
    daemon.shutdown()
    thread.join(timeout=10)


def graph_of(session: zenoh.Session) -> tuple[list[list[str]], dict[str, str]]:
    """The nodes' chunks, and each publisher's topic -> data key, from the tokens alone:
    ``@ros2_lv/<domain>/<zid>/<nid>/<id>/<NN|MP>/<enclave>/<ns>/<node>[/<topic>/<type>/
    <hash>/<qos>]``, each name's ``/`` as ``%``."""
    nodes, keys = [], {}
    for reply in session.liveliness().get("@ros2_lv/0/**", timeout=5.0):
        if reply.ok is None:
            continue
        chunks = str(reply.ok.key_expr).split("/")
        if chunks[5] == "NN":
            nodes.append(chunks)
        elif chunks[5] == "MP":
            topic = chunks[9].replace("%", "/")
            keys[topic] = f"{chunks[1]}/{topic.strip('/')}/{chunks[10]}/{chunks[11]}"
    return nodes, keys


class Recorder:
    """Every sample of some keys, by key, with the time it came; ``latched``: those of
    these publishers, subscribed to as a ROS 2 node does (a transient_local one with its
    history)."""

    def __init__(self, session: zenoh.Session, keys: dict[str, str],
                 latched: dict[str, dict[str, str]] | None = None) -> None:
        self.samples: dict[str, list[bytes]] = defaultdict(list)
        self.lock = threading.Lock()
        self.subscribers = [session.declare_subscriber(key, self._taker(name))
                            for name, key in keys.items()]
        self.subscribers += [rmw.subscribe(session, publisher, self._taker(name))
                             for name, publisher in (latched or {}).items()]

    def _taker(self, name: str):
        def take(sample: zenoh.Sample) -> None:
            with self.lock:
                self.samples[name].append(sample.payload.to_bytes())
        return take

    def of(self, name: str) -> list[bytes]:
        with self.lock:
            return list(self.samples[name])

    def close(self) -> None:
        for s in self.subscribers:
            s.undeclare()


def pan_of(seen: Recorder) -> float:
    """The pan of the last joint_states seen [rad] (NaN before one)."""
    states = seen.of("joint_states")
    return decode(states[-1], "sensor_msgs/msg/JointState").position[0] if states else math.nan


def decode(data: bytes, ros_type: str):
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(data, ros_type)


def stamp_s(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def quaternion_matrix(q) -> np.ndarray:
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def compose(chain: list) -> tuple[np.ndarray, np.ndarray]:
    """The pose of the chain's last child in its first parent (ROS transforms)."""
    R, t = np.eye(3), np.zeros(3)
    for tf in chain:
        r = quaternion_matrix(tf.transform.rotation)
        v = tf.transform.translation
        t = t + R @ np.array([v.x, v.y, v.z])
        R = R @ r
    return R, t


def frames_checked(seen: Recorder, states: dict[float, dict], model) -> int:
    """How many /tf samples, each with the state of its stamp, give through /tf_static
    each camera's optical frame where headd's kinematics put it at those joints."""
    static = {t.child_frame_id: t for t in
              decode(seen.of("tf_static")[0], "tf2_msgs/msg/TFMessage").transforms}
    checked = 0
    for data in seen.of("tf"):
        tfs = {t.child_frame_id: t for t in decode(data, "tf2_msgs/msg/TFMessage").transforms}
        state = states.get(round(stamp_s(tfs["headd/sim/pan"].header), 6))
        if state is None:
            continue
        readings = {n: a["position_deg"] for n, a in state["axes"].items()}
        centres = []
        for side, pose in zip(("left", "right"), camera_poses(model, readings), strict=True):
            chain = [tfs["headd/sim/pan"], tfs["headd/sim/tilt"],
                     tfs[f"headd/sim/{side}_vergence"], static[f"headd/sim/{side}_optical"]]
            assert [t.header.frame_id for t in chain] == [
                "headd/sim/base", "headd/sim/pan", "headd/sim/tilt", f"headd/sim/{side}_vergence"]
            R, t = compose(chain)
            to_ros = np.array([[0, 0, 1], [-1, 0, 0], [0, 1, 0]], float)
            # The optical axis (z of the optical frame) and centre, as headd's kinematics say.
            assert np.allclose(R[:, 2], to_ros @ pose.axis, atol=1e-9)
            assert np.allclose(R[:, 1], to_ros @ (pose.rotation[1]), atol=1e-9)
            assert np.allclose(t * 1000, to_ros @ pose.centre, atol=1e-6)
            centres.append(t)
        # The optical centres a baseline apart (the ideal unit: no optical offset).
        assert np.linalg.norm(centres[0] - centres[1]) * 1000 == pytest.approx(
            model.geometry.baseline_mm, abs=1e-6)
        checked += 1
    return checked


def test_the_node_and_its_publishers_are_found_by_their_tokens(ros_daemon):
    _, endpoint = ros_daemon
    client = open_session(BusSettings(mode="client", connect=(endpoint,)))
    try:
        nodes, keys = graph_of(client)
    finally:
        client.close()
    assert [(n[7], n[8]) for n in nodes] == [("%headd%sim", "headd")]
    assert {f"{NAMESPACE}/joint_states", "/tf", "/tf_static", f"{NAMESPACE}/depth_point",
            f"{NAMESPACE}/depth_map", f"{NAMESPACE}/left/image_raw/compressed",
            f"{NAMESPACE}/right/camera_info"} <= set(keys)
    assert keys[f"{NAMESPACE}/joint_states"].startswith(
        "0/headd/sim/joint_states/sensor_msgs::msg::dds_::JointState_/RIHS01_")


def test_joints_frames_points_and_images_agree_with_the_json(ros_daemon):
    daemon, endpoint = ros_daemon
    client = open_session(BusSettings(mode="client", connect=(endpoint,)))
    operator = Client(HEAD, endpoint)
    try:
        _, keys = graph_of(client)
        wanted = {name: keys[f"{NAMESPACE}/{name}"] for name in
                  ("joint_states", "depth_point", "left/image_raw/compressed",
                   "right/image_raw/compressed", "left/camera_info")}
        wanted.update(tf=keys["/tf"], state=f"headd/{HEAD}/state",
                      point=f"headd/{HEAD}/depth/point")
        seen = Recorder(client, wanted, {"tf_static": rmw.publishers(client)["/tf_static"]})
        reply = operator.call("fixate", {"azimuth_deg": 17.0, "elevation_deg": 0.0},
                              timeout_s=60.0)
        assert reply["ok"], reply
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and not (
                seen.of("depth_point") and len(seen.of("tf_static")) >= 1
                and len(seen.of("left/image_raw/compressed")) >= 2):
            time.sleep(0.1)
        seen.close()
    finally:
        operator.close()
        client.close()
    # Joints: each JointState beside the JSON state of the same stamp.
    states = {m["t"]: m for m in map(json.loads, seen.of("state"))}
    joints = [decode(d, "sensor_msgs/msg/JointState") for d in seen.of("joint_states")]
    pairs = [(j, states[round(stamp_s(j.header), 6)]) for j in joints
             if round(stamp_s(j.header), 6) in states]
    assert len(pairs) >= 5, (len(joints), len(states))
    for js, state in pairs:
        assert list(js.name) == ["pan", "tilt", "left_vergence", "right_vergence"]
        for name, rad, rad_s in zip(js.name, js.position, js.velocity, strict=True):
            axis = state["axes"][name]
            assert abs(rad - math.radians(axis["position_deg"])) < 1e-6
            assert abs(rad_s - math.radians(axis["velocity_deg_s"])) < 1e-6
    # The depth point: the JSON one's direction and distance, in metres.
    (point_json,) = [json.loads(d) for d in seen.of("point")]
    (point,) = [decode(d, "geometry_msgs/msg/PointStamped") for d in seen.of("depth_point")]
    az, el = math.radians(point_json["azimuth_deg"]), math.radians(point_json["elevation_deg"])
    z = point_json["z_mm"]
    # ROS axes (x forward, y left, z up) of headd's direction (x right, y up, z forward).
    expected_mm = z * np.array([math.cos(el) * math.cos(az), -math.cos(el) * math.sin(az),
                                math.sin(el)])
    got_mm = 1000.0 * np.array([point.point.x, point.point.y, point.point.z])
    assert np.abs(got_mm - expected_mm).max() < 0.001
    assert point.header.frame_id == "headd/sim/base"
    # /tf: base -> pan -> tilt -> vergence, /tf_static: -> optical; at each state's joints.
    assert frames_checked(seen, states, daemon.model) >= 3
    model = daemon.model
    # Images: JPEGs of the camera's size, their camera_info that camera.
    camera = model.camera
    for name in ("left/image_raw/compressed", "right/image_raw/compressed"):
        image = decode(seen.of(name)[-1], "sensor_msgs/msg/CompressedImage")
        assert image.format == "mono8; jpeg compressed mono8"
        pixels = cv2.imdecode(np.asarray(image.data, np.uint8), cv2.IMREAD_UNCHANGED)
        assert pixels.shape == (camera.height, camera.width)
        assert image.header.frame_id == f"headd/sim/{name.split('/')[0]}_optical"
        assert abs(stamp_s(image.header) - time.time()) < 30
    info = decode(seen.of("left/camera_info")[-1], "sensor_msgs/msg/CameraInfo")
    assert (info.width, info.height) == (camera.width, camera.height)
    assert info.k[0] == pytest.approx(camera.focal_px) and info.k[2] == pytest.approx(camera.cx)


def test_every_gid_headd_sends_is_rmw_zenohs_of_its_token(ros_daemon):
    """Each topic's attachment carries XXH3-128 of its publisher's token, laid out as
    rmw_zenoh does (tests/headd/ros2/rmw.py: no headd code), on every topic the node
    publishes: the whole frames while subscribed, the depth topics once it fixates."""
    daemon, endpoint = ros_daemon
    client = open_session(BusSettings(mode="client", connect=(endpoint,)))
    operator = Client(HEAD, endpoint)
    gids: dict[str, set[bytes]] = defaultdict(set)

    def taker(topic: str):
        def take(sample: zenoh.Sample) -> None:
            gids[topic].add(sample.attachment.to_bytes()[17:])
        return take
    try:
        found = rmw.publishers(client)
        subscribers = [rmw.subscribe(client, pub, taker(topic)) for topic, pub in found.items()]
        assert operator.call("fixate", {"azimuth_deg": -12.0, "elevation_deg": 3.0},
                             timeout_s=60.0)["ok"]
        deadline = time.monotonic() + 10
        while set(gids) != set(found) and time.monotonic() < deadline:
            time.sleep(0.1)
        for subscriber in subscribers:
            subscriber.undeclare()
    finally:
        operator.close()
        client.close()
    assert set(found) == {pub.topic for pub in daemon.state.ros2.publications.values()}
    assert set(gids) == set(found), set(found) - set(gids)
    for topic, pub in found.items():
        assert gids[topic] == {rmw.gid(pub["token"])}, topic


def test_tf_static_is_sent_once_and_a_late_recording_still_has_it(ros_daemon, tmp_path):
    """No re-send: a volatile subscriber gets no /tf_static (it was sent when the node
    opened; a second's re-send used to reach it); ``headd record``, started now, asks for
    its history and writes it."""
    from headd.ros2.bag import BagWriter
    from headd.ros2.record import Recording, RecordSettings

    _, endpoint = ros_daemon
    client = Client(HEAD, endpoint)
    plain: list[bytes] = []
    try:
        key = rmw.publishers(client.session)["/tf_static"]["key"]
        subscriber = client.session.declare_subscriber(
            key, lambda s: plain.append(s.payload.to_bytes()))
        recording = Recording(client, BagWriter(tmp_path / "late"), RecordSettings(HEAD))
        recording.start()
        deadline = time.monotonic() + 2.5              # more than two of the old re-sends
        while time.monotonic() < deadline:
            time.sleep(0.1)
        recording.stop()
        subscriber.undeclare()
    finally:
        client.close()
    assert plain == []
    assert recording.bag.counts.get("/tf_static") == 1, recording.bag.counts
