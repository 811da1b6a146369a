"""Issue 31, item 7 (Done-when 4): with [ros2] router, the daemon joins a ROS 2 graph as
rmw_zenoh's nodes do, a peer connected to the graph's router (here a Zenoh router in
another process on a free port, standing in for rmw_zenohd), listening on a port of its
own; a client connected to the router only finds its node, receives joint_states, /tf
and robot_description, and headd's own client commands it through the router."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
import threading
import time

from headd.bus import Client
from headd.bus.session import BusSettings, open_session
from headd.config import parse_config
from headd.daemon import Daemon
from tests.conftest import free_port
from tests.headd.ros2 import rmw
from tests.headd.ros2.test_daemon import Recorder, decode, graph_of, pan_of

ROUTER = textwrap.dedent("""
    import json, sys, time, zenoh
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"router"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("listen/endpoints", json.dumps([sys.argv[1]]))
    with zenoh.open(cfg):
        print("READY", flush=True)
        sys.stdin.read()          # until the test closes it (or ends)
""")
NS = "/headd/sim"
PAN_RAD = math.radians(12.0)


def test_a_peer_of_the_graphs_router_is_seen_and_commanded_through_it():
    router_endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = subprocess.Popen([sys.executable, "-c", ROUTER, router_endpoint], text=True,
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    try:
        assert router.stdout.readline().strip() == "READY"
        config = parse_config({"zenoh": {"listen": [f"tcp/127.0.0.1:{free_port()}"]},
                               "daemon": {"explore_on_start": False},
                               "ros2": {"enabled": True, "router": router_endpoint,
                                        "image_rate_hz": 0.0}})
        assert config.zenoh.connect == ()          # the router is ros2.router's alone
        daemon = Daemon(config)
        thread = threading.Thread(target=daemon.run, daemon=True)
        thread.start()
        try:
            assert daemon.ready.wait(timeout=60), daemon.error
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
                deadline = time.monotonic() + 5       # the latched one at once; the move's end
                while time.monotonic() < deadline and not (
                        seen.of("robot_description") and abs(pan_of(seen) - PAN_RAD) < 1e-3):
                    time.sleep(0.05)
                seen.close()
            finally:
                operator.close()
                ros_client.close()
        finally:
            daemon.shutdown()
            thread.join(timeout=10)
    finally:
        router.stdin.close()
        router.wait(timeout=10)
    joints = [decode(d, "sensor_msgs/msg/JointState") for d in seen.of("joint_states")]
    assert len(joints) >= 3 and len(seen.of("tf")) >= 3
    assert abs(joints[-1].position[0] - PAN_RAD) < 1e-3
    description = decode(seen.of("robot_description")[-1], "std_msgs/msg/String").data
    assert '<joint name="pan" type="revolute">' in description
