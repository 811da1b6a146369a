"""Issue 31, items 3 and 5 (Done-when 3): robot_description is a URDF that ROS's own
parser (urdf_parser_py) reads without a complaint, with one revolute joint per axis of
the head's shape at its configured soft limits and speed, and its forward kinematics
(composed here from the parsed origins and axes, as the URDF spec defines them, not with
headd's code) at a published joint_states is the /tf published with it; /diagnostics
reports the controller, each camera and the mode."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import numpy as np
import pytest
import zenoh
from urdf_parser_py import urdf as urdf_parser
from urdf_parser_py.xml_reflection import core as xml_reflection

from headd.bus import Client
from headd.bus.session import BusSettings, open_session
from headd.config import parse_config
from headd.daemon import Daemon
from headd.drivers.kinematics import CameraMount, Kinematics
from headd.drivers.model import HEAD_SHAPES
from headd.ros2.frames import frame_names, transforms
from headd.ros2.urdf import robot_description
from tests.conftest import free_port, running_daemon
from tests.headd.ros2 import rmw
from tests.headd.ros2.test_daemon import (
    Recorder,
    decode,
    pan_of,
    quaternion_matrix,
    stamp_s,
)

HEAD = "sim"
NS = f"/headd/{HEAD}"
# Soft limits and speeds other than the preset's, so that the URDF's are seen to be these.
AXES = {"pan": {"min_deg": -70.0, "max_deg": 80.0, "speed_deg_s": 45.0},
        "tilt": {"min_deg": -20.0, "max_deg": 35.0, "speed_deg_s": 30.0},
        "left_vergence": {"min_deg": -10.0, "max_deg": 40.0, "speed_deg_s": 120.0},
        "right_vergence": {"min_deg": -12.0, "max_deg": 38.0, "speed_deg_s": 110.0}}


def parse_strictly(text: str) -> urdf_parser.URDF:
    """The URDF as urdf_parser_py reads it, failing on anything it only warns of (an
    unknown tag or attribute), with one root and every joint's links declared."""
    complaints: list[str] = []
    was, xml_reflection.on_error = xml_reflection.on_error, complaints.append
    try:
        robot = urdf_parser.URDF.from_xml_string(text.encode())
    finally:
        xml_reflection.on_error = was
    assert complaints == []
    links = [link.name for link in robot.links]
    assert len(set(links)) == len(links)
    assert {j.parent for j in robot.joints} | {j.child for j in robot.joints} <= set(links)
    assert robot.get_root() == f"{NS.strip('/')}/base"
    return robot


def axis_angle(axis, angle: float) -> np.ndarray:
    a = np.asarray(axis, float)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def joint_transform(joint, position: float) -> tuple[np.ndarray, np.ndarray]:
    """A joint's child in its parent (URDF: the origin's xyz and rpy, fixed axes x, y, z,
    then the turn about the axis by the position)."""
    roll, pitch, yaw = joint.origin.rpy
    rotation = axis_angle((0, 0, 1), yaw) @ axis_angle((0, 1, 0), pitch) @ axis_angle(
        (1, 0, 0), roll)
    if joint.type == "revolute":
        rotation = rotation @ axis_angle(joint.axis, position)
    return rotation, np.array(joint.origin.xyz, float)


def angle_between(a: np.ndarray, b: np.ndarray) -> float:
    return math.acos(max(-1.0, min(1.0, (np.trace(a.T @ b) - 1) / 2)))


def shape_config(shape: str) -> dict:
    return {"head": {"shape": shape},
            "axes": {n: v for n, v in AXES.items() if n in HEAD_SHAPES[shape]}}


@pytest.mark.parametrize("shape", sorted(HEAD_SHAPES))
def test_one_revolute_joint_per_axis_of_the_shape_at_its_limits_and_speed(shape):
    model = parse_config(shape_config(shape)).model
    robot = parse_strictly(robot_description(model, Kinematics(), f"{NS.strip('/')}/"))
    revolute = {j.name: j for j in robot.joints if j.type == "revolute"}
    assert sorted(revolute) == sorted(HEAD_SHAPES[shape])
    for name, joint in revolute.items():
        given = AXES[name]
        assert joint.limit.lower == pytest.approx(math.radians(given["min_deg"]), abs=1e-15)
        assert joint.limit.upper == pytest.approx(math.radians(given["max_deg"]), abs=1e-15)
        assert joint.limit.velocity == pytest.approx(math.radians(given["speed_deg_s"]))
    optical = sorted(link.name for link in robot.links if link.name.endswith("_optical"))
    assert optical == [f"headd/sim/{side}_optical" for side in model.camera_sides]


def test_forward_kinematics_of_a_calibrated_head_is_its_tf():
    """Zero offsets, a pan lean, moved pivots and optical centres: the URDF's joints at
    the readings give each frame headd's kinematics put on /tf and /tf_static."""
    calibrated = Kinematics(
        zero_offsets_deg={"pan": 1.5, "tilt": -0.7, "left_vergence": 0.3,
                          "right_vergence": -0.4},
        pan_lean_deg=(0.5, -0.3),
        left=CameraMount(pivot_mm=(1.0, 2.0, 3.0), centre_mm=(0.5, 4.0)),
        right=CameraMount(pivot_mm=(-1.0, 0.5, 2.0), centre_mm=(-0.2, 3.0)))
    model = parse_config({"head": {"model": "humanoid"}}).model
    robot = parse_strictly(robot_description(model, calibrated, "headd/sim/"))
    readings = {"pan": 23.0, "tilt": -11.0, "left_vergence": 7.5, "right_vergence": 4.25}
    moving, fixed = frame_names(model)
    by_child = {j.child: j for j in robot.joints}
    for parent, child, rotation, xyz in transforms(model, readings, calibrated, "headd/sim/",
                                                   moving + fixed):
        joint = by_child[child]
        assert joint.parent == parent
        r, t = joint_transform(joint, math.radians(readings.get(joint.name, 0.0)))
        assert angle_between(r, rotation) < 1e-9
        assert np.abs(t - xyz).max() < 1e-9


# ---- on a running daemon ----------------------------------------------------------------
@pytest.fixture(scope="module")
def described() -> Iterator[tuple[Daemon, str]]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    config = parse_config({"zenoh": {"listen": [endpoint]}, "head": {"model": "humanoid"},
                           "axes": AXES, "daemon": {"explore_on_start": False},
                           "ros2": {"enabled": True, "image_rate_hz": 5.0}})
    with running_daemon(config) as daemon:
        yield daemon, endpoint


def wait_for(condition, within_s: float) -> None:
    deadline = time.monotonic() + within_s
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.05)


def record(session: zenoh.Session, names: dict[str, str]) -> Recorder:
    """Each topic as a ROS 2 node subscribes to it (a latched one with its history)."""
    publishers = rmw.publishers(session)
    return Recorder(session, {}, {name: publishers[topic] for name, topic in names.items()})


def test_urdf_forward_kinematics_at_published_joint_states_is_the_published_tf(described):
    _, endpoint = described
    client = open_session(BusSettings(mode="client", connect=(endpoint,)))
    operator = Client(HEAD, endpoint)
    try:
        seen = record(client, {"joint_states": f"{NS}/joint_states", "tf": "/tf",
                               "tf_static": "/tf_static",
                               "robot_description": f"{NS}/robot_description"})
        reply = operator.call("move", {"axes": {"pan": 31.0, "tilt": -14.0, "left_vergence": 9.0,
                                                "right_vergence": 6.5}}, timeout_s=60.0)
        assert reply["ok"], reply
        # The latched topics come at once (their history): wait for the move's end too.
        wait_for(lambda: seen.of("robot_description") and seen.of("tf_static")
                 and pan_of(seen) == pytest.approx(math.radians(31.0), abs=1e-4), 5.0)
        seen.close()
    finally:
        operator.close()
        client.close()
    robot = parse_strictly(decode(seen.of("robot_description")[-1], "std_msgs/msg/String").data)
    by_child = {j.child: j for j in robot.joints}
    static = {t.child_frame_id: t for t in
              decode(seen.of("tf_static")[-1], "tf2_msgs/msg/TFMessage").transforms}
    tfs = {}
    for data in seen.of("tf"):
        message = decode(data, "tf2_msgs/msg/TFMessage")
        tfs[round(stamp_s(message.transforms[0].header), 9)] = message.transforms
    checked = moved = 0
    for data in seen.of("joint_states"):
        js = decode(data, "sensor_msgs/msg/JointState")
        published = tfs.get(round(stamp_s(js.header), 9))
        if published is None:
            continue
        positions = dict(zip(js.name, js.position, strict=True))
        for tf in [*published, *static.values()]:
            joint = by_child[tf.child_frame_id]
            assert joint.parent == tf.header.frame_id
            r, t = joint_transform(joint, positions.get(joint.name, 0.0))
            v = tf.transform.translation
            assert np.abs(t - [v.x, v.y, v.z]).max() < 1e-6
            assert angle_between(r, quaternion_matrix(tf.transform.rotation)) < 1e-6
        checked += 1
        moved += abs(positions["pan"]) > 0.1
    assert checked >= 5 and moved >= 1, (checked, moved)
    # The pan turned right (+31 deg in headd's reading) is, in the URDF, a turn about -z:
    # base -> pan's rotation has the forward axis (x) towards -y (the right).
    final = {t.child_frame_id: t for t in published}
    pan = quaternion_matrix(final["headd/sim/pan"].transform.rotation)
    assert pan[1, 0] == pytest.approx(-math.sin(math.radians(31.0)), abs=1e-3)


def test_diagnostics_report_the_controller_each_camera_and_the_mode(described):
    _, endpoint = described
    client = open_session(BusSettings(mode="client", connect=(endpoint,)))
    try:
        # An image subscriber has the idle daemon grab pairs, at the image rate.
        seen = record(client, {"diagnostics": "/diagnostics",
                               "image": f"{NS}/left/image_raw/compressed"})
        wait_for(lambda: len(seen.of("diagnostics")) >= 4, 10.0)
        seen.close()
    finally:
        client.close()
    arrays = [decode(d, "diagnostic_msgs/msg/DiagnosticArray") for d in seen.of("diagnostics")]
    assert len(arrays) >= 4
    # About once a second (wide bounds: a loaded machine).
    stamps = [stamp_s(a.header) for a in arrays]
    assert all(0.5 < b - a < 5.0 for a, b in zip(stamps[:-1], stamps[1:], strict=True))
    status = {s.name: s for s in arrays[-1].status}
    assert sorted(status) == ["headd/sim: controller", "headd/sim: left camera",
                              "headd/sim: mode", "headd/sim: right camera"]
    controller = status["headd/sim: controller"]
    assert (controller.level, controller.message) == (0, "link up")
    assert {v.key: v.value for v in controller.values}["backend"] == "sim"
    mode = status["headd/sim: mode"]
    assert (mode.level, mode.message) == (0, "idle")
    camera = {v.key: v.value for v in status["headd/sim: left camera"].values}
    assert int(camera["pairs"]) > 0 and camera["dropped"] == "0"
    # The daemon grabs at the image rate (5 Hz) while idle: the pairs' rate is seen.
    assert 1.0 < float(camera["rate_hz"]) < 30.0, camera
