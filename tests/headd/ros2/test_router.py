"""Issue 31, item 7 (Done-when 4): with [ros2] router, the daemon joins a ROS 2 graph as
rmw_zenoh's nodes do, a peer connected to the graph's router (here a Zenoh router in
another process on a free port, standing in for rmw_zenohd), listening on a port of its
own; a client connected to the router only finds its node, receives joint_states, /tf
and robot_description, and headd's own client commands it through the router."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import pytest

from headd.bus import Client
from headd.bus.session import BusSettings, open_session
from headd.config import parse_config
from headd.daemon import Daemon
from tests.conftest import free_port, running_daemon, start_router, stop_process
from tests.headd.ros2 import rmw
from tests.headd.ros2.test_daemon import Recorder, decode, graph_of

NS = "/headd/sim"


@pytest.fixture(scope="module")
def graph() -> Iterator[tuple[str, Daemon]]:
    """A router on a free port (rmw_zenohd's stand-in) and a daemon, a peer listening on
    a port of its own, connected to it by ros2.router."""
    router_endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = start_router(router_endpoint)
    try:
        config = parse_config({"zenoh": {"listen": [f"tcp/127.0.0.1:{free_port()}"]},
                               "daemon": {"explore_on_start": False},
                               "ros2": {"enabled": True, "router": router_endpoint,
                                        "image_rate_hz": 0.0}})
        assert config.zenoh.connect == ()          # the router is ros2.router's alone
        with running_daemon(config) as daemon:
            yield router_endpoint, daemon
    finally:
        stop_process(router)


def test_a_peer_of_the_graphs_router_is_seen_and_commanded_through_it(graph):
    router_endpoint, _daemon = graph
    ros_client = open_session(BusSettings(mode="client", connect=(router_endpoint,)))
    operator = Client("sim", router_endpoint)
    try:
        deadline = time.monotonic() + 10
        nodes, keys = graph_of(ros_client)
        while not nodes and time.monotonic() < deadline:
            time.sleep(0.2)
            nodes, keys = graph_of(ros_client)
        assert [(n[7], n[8]) for n in nodes] == [("%headd%sim", "headd")]
        seen = Recorder(ros_client, {
            "joint_states": keys[f"{NS}/joint_states"], "tf": keys["/tf"]}, {
            "robot_description": rmw.publishers(ros_client)[f"{NS}/robot_description"]})
        # headd's own client, through the router: a move, and the joints follow.
        reply = operator.call("move", {"axes": {"pan": 12.0}}, timeout_s=60.0)
        assert reply["ok"], reply
        # The move's reply says the axis is in position, within its tolerance: the joints
        # read 12 once it has settled.
        deadline = time.monotonic() + 5       # the latched one at once; the move's end
        while time.monotonic() < deadline and not (
                seen.of("robot_description") and _pan_at(seen, 12.0)):
            time.sleep(0.05)
        seen.close()
    finally:
        operator.close()
        ros_client.close()
    assert len(seen.of("joint_states")) >= 3 and len(seen.of("tf")) >= 3
    assert _pan_at(seen, 12.0)
    description = decode(seen.of("robot_description")[-1], "std_msgs/msg/String").data
    assert '<joint name="pan" type="revolute">' in description


def _pan_at(seen: Recorder, degrees: float) -> bool:
    """Whether a joint_states sample seen has pan at ``degrees`` (within 1e-3 rad)."""
    return any(abs(decode(d, "sensor_msgs/msg/JointState").position[0] - math.radians(degrees))
               < 1e-3 for d in seen.of("joint_states"))


def test_a_ros_client_on_the_router_only_commands_the_head(graph):
    """The commands of rmw_zenoh's conventions through the graph's router alone: a
    joint_command moves the head and joint_states show it, `home` homes it, `explore`
    starts and `stop` stops it, and a look_at's fixation comes out on depth_point."""
    router_endpoint, daemon = graph
    session = open_session(BusSettings(mode="client", connect=(router_endpoint,)))
    try:
        _command_through(daemon, session)
    finally:
        session.close()


def _command_through(daemon: Daemon, session) -> None:
    from tests.headd.ros2.test_commands import (
        Latest,
        ServiceClient,
        entities,
        joint_state,
        point_stamped,
        publisher_attachment,
        true_axes,
        wait_idle,
    )

    deadline = time.monotonic() + 10
    found = entities(session)
    while ("SS", f"{NS}/home") not in found and time.monotonic() < deadline:
        time.sleep(0.2)
        found = entities(session)
    states = Latest(session, found["MP", f"{NS}/joint_states"][0])
    points = Latest(session, found["MP", f"{NS}/depth_point"][0])
    try:
        wait_idle(daemon)
        t0 = time.monotonic()
        session.put(found["MS", f"{NS}/joint_command"][0],
                    joint_state(["pan"], [math.radians(-8.0)]), attachment=publisher_attachment(1))
        while not any(abs(decode(s, "sensor_msgs/msg/JointState").position[0]
                          - math.radians(-8.0)) < 1e-4 for s in states.since(t0)):
            assert time.monotonic() - t0 < 15, "joint_states never showed the joint_command"
            time.sleep(0.05)
        wait_idle(daemon)
        assert ServiceClient(session, found["SS", f"{NS}/home"][0]).call()[0]
        assert true_axes(daemon)["pan"][0] == pytest.approx(0.0, abs=0.01)
        started, said = ServiceClient(session, found["SS", f"{NS}/explore"][0]).call()
        assert started, said
        stopped, said = ServiceClient(session, found["SS", f"{NS}/stop"][0]).call()
        assert stopped, said
        wait_idle(daemon)
        t0 = time.monotonic()
        session.put(found["MS", f"{NS}/look_at"][0],
                    point_stamped("headd/sim/base", (1.2, 0.1, 0.05)),
                    attachment=publisher_attachment(2))
        while not points.since(t0):
            assert time.monotonic() - t0 < 10, "no depth_point after the look_at"
            time.sleep(0.02)
    finally:
        states.close()
        points.close()
