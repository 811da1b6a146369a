"""``headd bench bus``: depth-point and state latency to a subscriber in another process,
the state's CDR path (ROS 2's JointState and /tf, [ros2]) beside its JSON, and the state
rate sustained."""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from typing import Any

from headd.bench.common import free_endpoint, machine
from headd.drivers.model import KIEL

_RECEIVER = """
import json, struct, sys, time, zenoh
endpoint, seconds = sys.argv[1], float(sys.argv[2])
cfg = zenoh.Config()
cfg.insert_json5("mode", '"peer"')
cfg.insert_json5("scouting/multicast/enabled", "false")
cfg.insert_json5("scouting/delay", "0")
cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
lat = {"depth/point": [], "state": [], "joint_states": []}
def on(sample):
    now = time.monotonic()
    key = str(sample.key_expr).split("/", 2)[2]
    lat[key].append(now - json.loads(sample.payload.to_bytes())["t_mono"])
def on_cdr(sample):
    now = time.time()
    # A JointState's CDR: 4 bytes of encapsulation, then its header's stamp (sec, nanosec).
    sec, nanosec = struct.unpack_from("<iI", sample.payload.to_bytes(), 4)
    lat["joint_states"].append(now - (sec + nanosec * 1e-9))
with zenoh.open(cfg) as s:
    subs = [s.declare_subscriber("headd/bench/" + k, on) for k in ("depth/point", "state")]
    subs.append(s.declare_subscriber("0/headd/bench/joint_states/**", on_cdr))
    print("READY", flush=True)
    sys.stdin.readline()
print(json.dumps(lat), flush=True)
"""


def bench_bus(args: argparse.Namespace) -> dict[str, Any]:
    """Publication-to-receipt latency of depth points and state samples (the messages
    the daemon sends) to a subscriber in another process, on the monotonic clock both
    processes share; and the state rate sustained when published as fast as the bus
    takes it. Loopback TCP, as the daemon's default endpoint."""
    from headd.bus import Bus, BusSettings
    from headd.bus.messages import depth_point_message, state_message
    from headd.explorer import DepthPoint
    from headd.ros2.output import Ros2Output
    from headd.sim.backend import SimController

    endpoint = free_endpoint()
    bus = Bus("bench", BusSettings(listen=(endpoint,)))
    bus.open()
    ros2 = Ros2Output(bus, KIEL, 0, "/headd/bench")
    ros2.open()
    receiver = subprocess.Popen([sys.executable, "-c", _RECEIVER, endpoint, "0"],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert receiver.stdout.readline().strip() == "READY"
        time.sleep(0.5)                       # the subscriber's declarations propagate
        motion = SimController(KIEL, unit=args.unit)
        motion.open()
        states = motion.read_state()
        point = DepthPoint(-11.8, 0.2, 6028.3, -2.6, 6, 0.3, 0.01,
                           {"pan": -14.7, "tilt": 0.2, "left_vergence": 4.1,
                            "right_vergence": -1.7}, 6024.0)
        for _ in range(args.points):          # paced as a fixation rate would never reach
            bus.publish("depth/point", depth_point_message("bench", point, 6.2, 1))
            time.sleep(0.005)
        for _ in range(args.points):
            bus.publish("state", state_message("bench", states, "idle"))
            time.sleep(0.005)
        for _ in range(args.points):        # the state as the daemon sends it with [ros2]
            ros2.joints(states, time.time())
            time.sleep(0.005)
        time.sleep(0.5)
        sent_before = bus.sent
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < args.seconds:
            bus.publish("state", state_message("bench", states, "idle"))
        elapsed = time.perf_counter() - t0
        time.sleep(0.5)
        rate = (bus.sent - sent_before) / elapsed
        receiver.stdin.write("\n")
        receiver.stdin.flush()
        lat = json.loads(receiver.stdout.readline())
    finally:
        receiver.kill()
        receiver.wait()
        bus.close()

    def summary(values: list[float], n: int) -> dict[str, Any]:
        ms = sorted(v * 1e3 for v in values[:n])
        return {"samples": len(ms), "median_ms": round(statistics.median(ms), 3),
                "p99_ms": round(ms[min(len(ms) - 1, int(0.99 * len(ms)))], 3)}

    return {"bench": "bus", "machine": machine(), "endpoint": endpoint,
            "depth_point_latency": summary(lat["depth/point"], args.points),
            "state_latency_paced": summary(lat["state"], args.points),
            # JointState and /tf, their CDR made from the state read (the JSON's stamp is
            # also taken before it is encoded).
            "state_cdr_latency_paced": summary(lat["joint_states"], args.points),
            "state_rate_sustained_per_s": round(rate, 1),
            "state_received": len(lat["state"]) - args.points,
            "dropped_by_the_queue": bus.dropped,
            "targets": {"depth_point_median_under_2_ms":
                        statistics.median(lat["depth/point"]) * 1e3 < 2.0}}
