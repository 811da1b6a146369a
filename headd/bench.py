"""``headd bench …``: performance figures as JSON, each beside a baseline from the same run."""

from __future__ import annotations

import argparse
import json
import logging
import platform
import re
import statistics
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from headd.drivers.clock import WALL_CLOCK
from headd.drivers.model import KIEL
from headd.drivers.trc import TrcController
from headd.sim.mechanics import SimHead
from headd.sim.pmac_server import PmacServer


def machine() -> dict[str, Any]:
    import os
    return {"python": platform.python_version(), "machine": platform.machine(),
            "cpus": os.cpu_count(), "processor": platform.processor() or platform.machine()}


def bench_serial(args: argparse.Namespace) -> dict[str, Any]:
    """Full four-axis state reads per second over the pty at each baud rate, beside the
    line's own limit for the same bytes (request and reply, 10 bits a byte, half duplex)."""
    results = []
    for baud in args.baud:
        head = SimHead(KIEL, WALL_CLOCK)
        with PmacServer(head, baudrate=baud) as server:
            ctl = TrcController(KIEL, port=server.path, baudrate=baud, timeout_s=1.0)
            ctl.open()
            try:
                ctl.read_state()
                in0, out0, n = server.bytes_in, server.bytes_out, 0
                t0 = time.perf_counter()
                while time.perf_counter() - t0 < args.seconds:
                    ctl.read_state()
                    n += 1
                elapsed = time.perf_counter() - t0
                req = (server.bytes_in - in0) / n
                rep = (server.bytes_out - out0) / n
            finally:
                ctl.close()
        rate = n / elapsed
        limit = baud / 10.0 / (req + rep)
        results.append({"baudrate": baud, "reads": n, "seconds": round(elapsed, 3),
                        "reads_per_s": round(rate, 2), "request_bytes": round(req, 1),
                        "reply_bytes": round(rep, 1), "line_limit_reads_per_s": round(limit, 2),
                        "fraction_of_line_limit": round(rate / limit, 3)})
    return {"bench": "serial", "machine": machine(), "results": results}


def _median_ms(fn: Callable[[], object], repeats: int) -> float:
    fn()                                   # warm caches, pools, OpenCV's first-call setup
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return round(statistics.median(times) * 1e3, 3)


def _accuracy(d: np.ndarray, valid: np.ndarray, truth: float) -> dict[str, float]:
    err = d[valid] - truth
    return {"rms_px": round(float(np.sqrt(np.mean(err ** 2))), 4) if err.size else None,
            "coverage": round(float(valid.mean()), 4)}


def bench_vision(args: argparse.Namespace) -> dict[str, Any]:
    """ms per 512x480 pair: center_disparity at each level and the dense map, beside
    OpenCV StereoBM (64 disparities, block 9) and StereoSGBM on the same pair, in the
    same run; and how right each is on that pair (it has a known disparity)."""
    import cv2

    from headd.vision import center_disparity, disparity_map, max_levels
    from headd.vision.synthetic import shifted_pair, to_uint8

    truth = args.disparity
    left_f, right_f = shifted_pair(truth, (480, 512), seed=args.seed)
    left, right = to_uint8(left_f), to_uint8(right_f)
    n = args.repeats
    bm = cv2.StereoBM_create(numDisparities=64, blockSize=9)
    sgbm = cv2.StereoSGBM_create(minDisparity=0, numDisparities=64, blockSize=9)
    levels = max_levels(left.shape)
    center = {str(level): _median_ms(lambda lv=level: center_disparity(left, right, lv), n)
              for level in range(levels)}
    dense_ms = _median_ms(lambda: disparity_map(left, right), n)
    bm_ms = _median_ms(lambda: bm.compute(left, right), n)
    sgbm_ms = _median_ms(lambda: sgbm.compute(left, right), max(3, n // 5))
    threads = cv2.getNumThreads()
    # For reference only: StereoBM as the dense map runs OpenCV (one thread). The ratio
    # is taken against StereoBM on OpenCV's own setting, the faster of the two.
    cv2.setNumThreads(1)
    try:
        bm_one_thread_ms = _median_ms(lambda: bm.compute(left, right), max(3, n // 5))
    finally:
        cv2.setNumThreads(threads)
    ours, confident = disparity_map(left, right)
    bm_d = bm.compute(left, right).astype(np.float32) / 16.0      # fixed point, 4 bits
    sgbm_d = sgbm.compute(left, right).astype(np.float32) / 16.0
    return {
        "bench": "vision", "machine": machine(),
        "pair": {"shape": list(left.shape), "disparity_px": truth, "seed": args.seed,
                 "kind": "textured plane, right(x) = left(x + d), uint8"},
        "repeats": n,
        "center_disparity_ms": center,
        "disparity_map_ms": dense_ms, "disparity_map_levels": levels,
        "stereo_bm_ms": bm_ms, "stereo_sgbm_ms": sgbm_ms,
        "stereo_bm_one_thread_ms": bm_one_thread_ms,
        # The dense map sets OpenCV single-threaded while it runs (vision.concurrency.
        # opencv_serial: the thread pool's wake-ups cost it more than they gain) and runs
        # on two threads of its own (the caller's and a helper: vision.dense, "the second
        # core"); center_disparity, StereoBM and StereoSGBM run on OpenCV's setting.
        "opencv_threads": {"setting": threads, "disparity_map": 1,
                           "center_disparity": threads, "stereo_bm": threads,
                           "stereo_sgbm": threads},
        "disparity_map_threads": 2,
        "ratios": {
            "disparity_map_over_stereo_bm": round(dense_ms / bm_ms, 3),
            "disparity_map_over_stereo_sgbm": round(dense_ms / sgbm_ms, 3),
            "center_level0_over_stereo_bm": round(center["0"] / bm_ms, 3),
        },
        "accuracy": {
            "disparity_map": _accuracy(ours, confident, truth),
            "stereo_bm": _accuracy(bm_d, bm_d >= 0, truth),
            "stereo_sgbm": _accuracy(sgbm_d, sgbm_d >= 0, truth),
        },
        "targets": {"center_disparity_level0_at_most_3_ms": center["0"] <= 3.0,
                    "disparity_map_no_slower_than_stereo_bm": dense_ms <= bm_ms},
    }


def bench_loop(args: argparse.Namespace) -> dict[str, Any]:
    """Vergence control cycles per second on the simulated head: each cycle reads the
    axes, measures Dc, applies the control law and commands the left axis. Rendering
    excluded: one pair for every cycle; included: a newly rendered pair every cycle.
    The levels follow a fixation as the loop runs it (4, 3, 2, 1, then 0 while it
    converges), since a fixed pair would never let the controller descend."""
    from headd.control import FAST, VergenceController
    from headd.explorer import Explorer, ExploreSettings
    from headd.simrig import SimRig

    rig = SimRig.build("lab")
    explorer = Explorer(rig.motion, rig.cameras, rig.model, rig.clock, ExploreSettings())
    explorer.look(0.0)
    fixed = rig.cameras.grab()
    top = explorer.coarsest_level
    schedule = list(range(top, 0, -1)) + [0, 0, 0, 0]
    n = args.cycles
    vc = VergenceController(FAST, rig.model.camera.focal_px, coarsest_level=top)

    def cycle(frame: Any, level: int) -> None:
        state = rig.motion.read_state()
        used, dc = explorer.measure_centre(frame.left, frame.right, level)
        step = vc.step(dc, used)
        target = state["left_vergence"].position_deg + step.delta_deg
        if rig.model.axes["left_vergence"].within_limits(target):
            rig.motion.move({"left_vergence": target})
        rig.clock.sleep(0.04)

    def run(render: bool) -> float:
        t0 = time.perf_counter()
        for k in range(n):
            cycle(rig.cameras.grab() if render else fixed, schedule[k % len(schedule)])
        return n / (time.perf_counter() - t0)

    per_level = {str(level): _median_ms(lambda lv=level: cycle(fixed, lv), 30)
                 for level in range(top, -1, -1)}
    excluded = run(render=False)
    included = run(render=True)
    return {"bench": "loop", "machine": machine(), "cycles": n,
            "level_schedule": schedule,
            "cycles_per_s_rendering_excluded": round(excluded, 1),
            "cycles_per_s_rendering_included": round(included, 1),
            "ms_per_cycle_by_level_rendering_excluded": per_level,
            "render_ms_per_pair": _median_ms(rig.cameras.grab, 20),
            "camera_frame_rate_hz": 25.0,
            "targets": {"at_least_100_cycles_per_s_rendering_excluded": excluded >= 100,
                        "rendering_faster_than_the_camera": included >= 25.0}}


_RECEIVER = """
import json, sys, time, zenoh
endpoint, seconds = sys.argv[1], float(sys.argv[2])
cfg = zenoh.Config()
cfg.insert_json5("mode", '"peer"')
cfg.insert_json5("scouting/multicast/enabled", "false")
cfg.insert_json5("scouting/delay", "0")
cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
lat = {"depth/point": [], "state": []}
def on(sample):
    now = time.monotonic()
    key = str(sample.key_expr).split("/", 2)[2]
    lat[key].append(now - json.loads(sample.payload.to_bytes())["t_mono"])
with zenoh.open(cfg) as s:
    subs = [s.declare_subscriber("headd/bench/" + k, on) for k in lat]
    print("READY", flush=True)
    sys.stdin.readline()
print(json.dumps(lat), flush=True)
"""


def bench_bus(args: argparse.Namespace) -> dict[str, Any]:
    """Publication-to-receipt latency of depth points and state samples (the messages
    the daemon sends) to a subscriber in another process, on the monotonic clock both
    processes share; and the state rate sustained when published as fast as the bus
    takes it. Loopback TCP, as the daemon's default endpoint."""
    import subprocess
    import sys

    from headd.bus import Bus, BusSettings
    from headd.explorer import DepthPoint
    from headd.bus.messages import depth_point_message, state_message
    from headd.sim.backend import SimController

    import socket
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    endpoint = f"tcp/127.0.0.1:{port}"
    bus = Bus("bench", BusSettings(listen=(endpoint,)))
    bus.open()
    receiver = subprocess.Popen([sys.executable, "-c", _RECEIVER, endpoint, "0"],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert receiver.stdout.readline().strip() == "READY"
        time.sleep(0.5)                       # the subscriber's declarations propagate
        motion = SimController(KIEL)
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
            "state_rate_sustained_per_s": round(rate, 1),
            "state_received": len(lat["state"]) - args.points,
            "dropped_by_the_queue": bus.dropped,
            "targets": {"depth_point_median_under_2_ms":
                        statistics.median(lat["depth/point"]) * 1e3 < 2.0}}


BENCHES: dict[str, Callable[[argparse.Namespace], dict[str, Any]]] = {
    "serial": bench_serial, "vision": bench_vision, "loop": bench_loop, "bus": bench_bus}


# ---- soak ------------------------------------------------------------------------------
_MOTOR_OR_JOG = re.compile(r"#(\d+)|J=([-+]?(?:\d+\.?\d*|\.\d+))", re.IGNORECASE)


class _WatchedPmacServer(PmacServer):
    """The simulator, counting every absolute move it is sent beyond the soft limits."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.moves = 0
        self.moves_outside_limits: list[str] = []

    def execute(self, line: bytes) -> bytes:
        motor = 1
        for m in _MOTOR_OR_JOG.finditer(line.decode("ascii", "replace")):
            if m.group(1):
                motor = int(m.group(1))
            else:
                self.moves += 1
                spec = self.head.axis(motor).spec
                deg = spec.to_deg(float(m.group(2)))
                if not spec.min_deg - 1e-6 <= deg <= spec.max_deg + 1e-6:
                    self.moves_outside_limits.append(f"{spec.name} {deg:.4f} deg")
        return super().execute(line)


class _ExceptionCounter(logging.Handler):
    """Every log record that carries a traceback: an exception nothing handled as
    expected (the daemon logs those with log.exception)."""

    def __init__(self) -> None:
        super().__init__(logging.ERROR)
        self.count = 0
        self.examples: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        if record.exc_info:
            self.count += 1
            if len(self.examples) < 5:
                self.examples.append(f"{record.name}: {record.getMessage()}: "
                                     f"{record.exc_info[1]!r}")


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def _command_client(endpoint: str, stop: threading.Event, seed: int,
                    tally: dict[str, Any]) -> None:
    """Send a mix of commands over Zenoh until ``stop``: good ones, ones beyond the soft
    limits (which must be refused), malformed ones."""
    import random

    from headd.bus import BusError, Client
    from headd.bus.messages import CommandError

    rng = random.Random(seed)
    client = Client("soak", endpoint)
    beyond = [("fixate", {"azimuth_deg": 150.0, "elevation_deg": 0.0}),
              ("fixate", {"azimuth_deg": 0.0, "elevation_deg": 70.0}),
              ("explore", {"azimuth": [-200.0, 0.0]})]
    try:
        while not stop.is_set():
            roll = rng.random()
            expect_refusal = False
            if roll < 0.40:
                command, payload = "fixate", {"azimuth_deg": rng.uniform(-35, 35),
                                              "elevation_deg": rng.uniform(-8, 8)}
            elif roll < 0.50:
                a = rng.uniform(-40, 25)
                command, payload = "explore", {"azimuth": [a, a + 12.0]}
            elif roll < 0.60:
                command, payload = beyond[rng.randrange(len(beyond))]
                expect_refusal = True
            elif roll < 0.65:
                command, payload = "home", None
            elif roll < 0.75:
                command, payload = "stop", None
            elif roll < 0.80:
                command, payload = "fixate", {"azimuth_deg": "ten", "elevation_deg": 0}
                expect_refusal = True
            else:
                command, payload = "status", None
            tally["sent"] += 1
            row = tally["by_command"].setdefault(command, {"sent": 0, "ok": 0, "refused": 0,
                                                           "no_answer": 0})
            row["sent"] += 1
            try:
                client.call(command, payload, timeout_s=30.0)
                row["ok"] += 1
                if expect_refusal:
                    tally["accepted_beyond_limits"] += 1
                if command == "explore":       # let it run a little, then end it
                    stop.wait(rng.uniform(1.0, 3.0))
                    client.call("stop", timeout_s=10.0)
            except CommandError as err:
                row["refused"] += 1
                if len(tally["refusals"]) < 200:
                    tally["refusals"].append(str(err)[:120])
            except BusError:
                row["no_answer"] += 1
            except Exception as err:          # the client's own failure, not the daemon's
                tally["client_errors"].append(repr(err))
            stop.wait(rng.uniform(0.05, 0.3))
    finally:
        client.close()


def bench_soak(args: argparse.Namespace) -> dict[str, Any]:
    """The daemon against the simulator with fault injection, while commands arrive over
    Zenoh. In one process: the PMAC simulator on a pty (replies dropped and corrupted at
    random, the cable pulled every ~30 s, one controller reset), the daemon driving it
    through the real trc driver with cameras rendering that simulator, and a Zenoh
    client sending commands."""
    import socket
    import tempfile

    from headd.config import parse_config
    from headd.daemon import Daemon
    from headd.sim.backend import SimStereoCamera
    from headd.sim.pmac_server import FaultKnobs
    from headd.sim.scene import build_scene

    from headd.config import ConfigError

    if not args.minutes > 0:
        raise ConfigError(f"--minutes {args.minutes:g}: allowed is a positive number")
    for name in ("drop_rate", "corrupt_rate"):
        if not 0.0 <= getattr(args, name) <= 1.0:
            raise ConfigError(f"--{name.replace('_', '-')} {getattr(args, name):g}: allowed "
                              "is a probability in [0, 1]")
    duration = args.minutes * 60.0
    outage_s = 0.5
    counter = _ExceptionCounter()
    logging.getLogger().addHandler(counter)
    previous_level = logging.getLogger().level
    if previous_level > logging.ERROR or previous_level == logging.NOTSET:
        logging.getLogger().setLevel(logging.ERROR)
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{sock.getsockname()[1]}"
    tmp = tempfile.mkdtemp(prefix="headd-soak-")
    head = SimHead(KIEL, WALL_CLOCK, power_on_deg={"pan": 3.0, "tilt": -2.0})
    knobs = FaultKnobs(drop_rate=args.drop_rate, corrupt_rate=args.corrupt_rate, seed=args.seed)
    server = _WatchedPmacServer(head, baudrate=115200, faults=knobs,
                                link_path=f"{tmp}/ttyTRC")
    server.start()
    config = parse_config({
        "head": {"name": "soak"},
        # A noisy line: short timeouts, so that a dropped reply costs 0.1 s, not 0.5.
        "motion": {"backend": "trc", "port": server.port, "timeout_s": 0.1, "retries": 1},
        "zenoh": {"listen": [endpoint]},
        "cameras": {"backend": "none"},
        "daemon": {"explore_on_start": False, "reconnect_initial_s": 0.05,
                   "reconnect_max_s": 0.5}}, source="soak")
    motion = TrcController(KIEL, port=server.port, baudrate=115200, timeout_s=0.1, retries=1)
    cameras = SimStereoCamera(KIEL, head, build_scene("lab"), clock=WALL_CLOCK)
    daemon = Daemon(config, motion=motion, cameras=cameras)
    thread = threading.Thread(target=daemon.run, name="headd-daemon", daemon=True)
    thread.start()
    if not daemon.ready.wait(timeout=120):
        server.stop()
        raise RuntimeError(f"the daemon did not start: {daemon.error}")
    tally: dict[str, Any] = {"sent": 0, "by_command": {}, "accepted_beyond_limits": 0,
                             "refusals": [], "client_errors": []}
    stop = threading.Event()
    client = threading.Thread(target=_command_client, args=(endpoint, stop, args.seed, tally),
                              name="soak-client", daemon=True)
    t0 = time.monotonic()
    # Memory is compared from the end of a warm-up (the first renderings, OpenCV's and
    # Zenoh's pools), a sixth of the run; the timeline shows the whole of it.
    warm_up_s = duration / 6
    rss_start: float | None = None
    memory_timeline: list[tuple[float, float]] = []
    next_sample = 0.0
    client.start()
    disconnect_at = [t for t in np.arange(15.0, duration - 5.0, 30.0)]
    reset_at = duration / 2 + 7.0 if duration >= 40 else None
    positions_outside: list[str] = []
    injected = {"disconnects": 0, "resets": 0}
    try:
        while (now := time.monotonic() - t0) < duration:
            if disconnect_at and now >= disconnect_at[0]:
                disconnect_at.pop(0)
                server.disconnect()
                injected["disconnects"] += 1
                time.sleep(outage_s)
                server.reconnect()
            if reset_at is not None and now >= reset_at:
                reset_at = None
                server.trigger_reset()
                injected["resets"] += 1
            if now >= next_sample:
                memory_timeline.append((round(now, 1), round(_rss_mb(), 1)))
                next_sample += max(5.0, duration / 60)
            if rss_start is None and now >= warm_up_s:
                rss_start = _rss_mb()
            with head.lock:
                for axis in head.axes.values():
                    deg = axis.spec.to_deg(axis.reported_counts)
                    if axis.homed and not axis.spec.min_deg - 0.01 <= deg <= axis.spec.max_deg + 0.01:
                        positions_outside.append(f"{axis.spec.name} {deg:.3f} deg")
            time.sleep(0.1)
        stop.set()
        client.join(timeout=40)
        # The last fault must be over before the figures are read.
        deadline = time.monotonic() + 10
        while (daemon.fault is not None or daemon.current is not None) and \
                time.monotonic() < deadline:
            time.sleep(0.1)
        rss_end = _rss_mb()
        if rss_start is None:
            rss_start = rss_end
        memory_timeline.append((round(time.monotonic() - t0, 1), round(rss_end, 1)))
        elapsed = time.monotonic() - t0
        recovered = daemon.fault is None and daemon.stalled is None
        final = daemon.motion.read_state() if recovered else {}
    finally:
        stop.set()
        t_stop = time.monotonic()
        daemon.shutdown()
        thread.join(timeout=10)
        shutdown_s = time.monotonic() - t_stop
        server.stop()
        logging.getLogger().removeHandler(counter)
        logging.getLogger().setLevel(previous_level)
    stats = dict(daemon.recovery_stats)
    faults_needing_recovery = injected["disconnects"] + injected["resets"]
    longest = max(daemon.recoveries, default=0.0)
    commands_ok = sum(r["ok"] for r in tally["by_command"].values())
    every_fault_recovered = (recovered and stats["recoveries"] >= faults_needing_recovery
                             and stats["recoveries"] == stats["link_faults"]
                             + stats["homing_lost"])
    refusals: dict[str, int] = {}
    for text in tally["refusals"]:
        reason = re.sub(r"-?\d+(\.\d+)?", "N", text)[:80]
        refusals[reason] = refusals.get(reason, 0) + 1
    return {
        "bench": "soak", "machine": machine(), "minutes": args.minutes,
        "seconds": round(elapsed, 1), "seed": args.seed,
        "faults_injected": {**knobs.injected, "replies": server.line_count,
                            "drop_rate": args.drop_rate, "corrupt_rate_per_reply":
                            args.corrupt_rate, "outage_s": outage_s,
                            "bytes_sent": server.bytes_out,
                            "corrupted_byte_fraction": round(
                                knobs.injected["corrupted"] / max(1, server.bytes_out), 6)},
        "commands": {"sent": tally["sent"], "ok": commands_ok,
                     "by_command": tally["by_command"],
                     "refusal_reasons": dict(sorted(refusals.items(),
                                                    key=lambda kv: -kv[1])[:12]),
                     "accepted_beyond_limits": tally["accepted_beyond_limits"],
                     "client_errors": tally["client_errors"][:5]},
        "recoveries": stats["recoveries"],
        "recovery": stats,
        "longest_recovery_s": round(longest, 3),
        "recovery_s": [round(r, 3) for r in daemon.recoveries],
        "moves_sent": server.moves,
        "commands_outside_soft_limits": len(server.moves_outside_limits)
        + tally["accepted_beyond_limits"],
        "moves_outside_soft_limits": server.moves_outside_limits[:5],
        "positions_outside_soft_limits": len(positions_outside),
        "unhandled_exceptions": counter.count,
        "unhandled_examples": counter.examples,
        "memory_mb": {"start": round(rss_start, 1), "end": round(rss_end, 1),
                      "growth": round(rss_end - rss_start, 1),
                      "start_after_s": round(warm_up_s, 1),
                      "what": "resident set of the one process: daemon, simulator, client",
                      "timeline_s_mb": memory_timeline},
        "homed_at_end": bool(final) and all(s.homed for s in final.values()),
        "daemon": {"points_measured": daemon.points_measured,
                   "transactions": motion.transactions,
                   "failed_transactions": motion.failed_transactions,
                   "resets_detected": motion.resets_detected,
                   "shutdown_s": round(shutdown_s, 3)},
        "targets": {
            "no_commands_outside_soft_limits": not server.moves_outside_limits
            and not tally["accepted_beyond_limits"] and not positions_outside,
            "no_unhandled_exceptions": counter.count == 0,
            "every_fault_recovered": every_fault_recovered,
            "longest_recovery_under_2_s": longest < 2.0,
            "memory_growth_under_10_mb": rss_end - rss_start < 10.0,
        },
    }


BENCHES["soak"] = bench_soak


# ---- flood -----------------------------------------------------------------------------
def _process_memory_mb(pid: int) -> dict[str, float]:
    """VmRSS (now) and VmHWM (its peak so far) of a process, in MB."""
    found: dict[str, float] = {}
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            key = line.split(":", 1)[0]
            if key in ("VmRSS", "VmHWM"):
                found[key] = int(line.split()[1]) / 1024.0
    return found


def _flood_client(endpoint: str, payload: Any, queries: int, timeout_s: float,
                  tally: dict[str, Any], lock: threading.Lock) -> None:
    """One attacker: a Zenoh session of its own sending ``queries`` oversized queries to
    cmd/status, one after the other, and counting what came back."""
    from headd.bus import BusError, Client

    try:
        client = Client("flood", endpoint)
    except BusError as err:
        with lock:
            tally["sessions_refused"] += 1
            tally["examples"].append(str(err)[:120])
        return
    try:
        for _ in range(queries):
            outcome = "no_reply"
            for reply in client.session.get("headd/flood/cmd/status", payload=payload,
                                            timeout=timeout_s):
                if reply.ok is not None:
                    outcome = "ok"
                    continue
                text = reply.err.payload.to_bytes()
                try:
                    error = json.loads(text).get("error", "")
                except ValueError:           # Zenoh's own "Timeout": nothing answered
                    continue
                outcome = "error"
                with lock:
                    tally["error_reply_bytes_max"] = max(tally["error_reply_bytes_max"],
                                                         len(text))
                    if len(tally["examples"]) < 3:
                        tally["examples"].append(error[:160])
            with lock:
                tally[outcome] += 1
    finally:
        client.close()


def _flood_status(endpoint: str, timeout_s: float) -> dict[str, Any] | None:
    """The daemon's status reply, or None when nothing answers."""
    from headd.bus import BusError, Client

    try:
        client = Client("flood", endpoint)
    except BusError:
        return None
    try:
        return client.call("status", timeout_s=timeout_s)
    except BusError:
        return None
    finally:
        client.close()


def _sample_rss(pid: int, t0: float, timeline: list[tuple[float, float]],
                stop: threading.Event) -> None:
    """Append (seconds, VmRSS MB) every 0.25 s until ``stop`` or the process is gone."""
    while not stop.wait(0.25):
        try:
            timeline.append((round(time.monotonic() - t0, 2),
                             round(_process_memory_mb(pid)["VmRSS"], 1)))
        except (OSError, KeyError):
            return


def _flood(endpoint: str, args: argparse.Namespace, tally: dict[str, Any]) -> list[float]:
    """The attack, round after round; the seconds each round took."""
    import zenoh

    size = int(args.mb * 1e6)
    # One payload for every query: the attacker's own memory stays one copy.
    payload = zenoh.ZBytes(b'{"pad":"' + b"x" * max(0, size - 10) + b'"}')
    lock = threading.Lock()
    seconds = []
    for _ in range(args.rounds):
        t_round = time.monotonic()
        attackers = [threading.Thread(target=_flood_client, args=(
            endpoint, payload, args.queries, args.timeout, tally, lock), daemon=True)
            for _ in range(args.clients)]
        for thread in attackers:
            thread.start()
        for thread in attackers:
            thread.join(timeout=args.queries * (args.timeout + 5) + 30)
        seconds.append(round(time.monotonic() - t_round, 2))
    return seconds


def _start_flood_daemon(endpoint: str) -> tuple[Any, str]:
    """``headd run`` on the simulator, idle, serving on ``endpoint``; and its log file."""
    import os
    import subprocess
    import sys
    import tempfile

    tmp = tempfile.mkdtemp(prefix="headd-flood-")
    config_path, log_path = os.path.join(tmp, "headd.toml"), os.path.join(tmp, "headd.log")
    with open(config_path, "w", encoding="utf-8") as f:
        f.write(f'[head]\nname = "flood"\n\n[zenoh]\nlisten = ["{endpoint}"]\n\n'
                "[daemon]\nexplore_on_start = false\n")
    with open(log_path, "wb") as log_file:
        daemon = subprocess.Popen([sys.executable, "-m", "headd", "run", "--config",
                                   config_path], stdout=subprocess.DEVNULL, stderr=log_file)
    return daemon, log_path


def bench_flood(args: argparse.Namespace) -> dict[str, Any]:
    """The daemon (``headd run`` on the simulator, in a process of its own) under a flood
    of oversized commands: ``--clients`` Zenoh sessions each send ``--queries`` queries of
    ``--mb`` MB to cmd/status, ``--rounds`` times over; the daemon's resident set is read
    from /proc/<pid>/status through the attack and the idle time after it, beside its
    baseline. Then a normal status must still be answered."""
    import os
    import shutil
    import socket
    import subprocess

    from headd.config import ConfigError

    for name in ("clients", "queries", "rounds"):
        if getattr(args, name) < 1:
            raise ConfigError(f"--{name} {getattr(args, name)}: allowed is an integer >= 1")
    if not 0 < args.mb <= 1024:
        raise ConfigError(f"--mb {args.mb:g}: allowed is a number in (0, 1024]")
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{sock.getsockname()[1]}"
    daemon, log_path = _start_flood_daemon(endpoint)
    timeline: list[tuple[float, float]] = []
    stop_sampling = threading.Event()
    tally: dict[str, Any] = {"ok": 0, "error": 0, "no_reply": 0, "sessions_refused": 0,
                             "error_reply_bytes_max": 0, "examples": []}
    try:
        deadline = time.monotonic() + 120
        while _flood_status(endpoint, 2.0) is None:
            if daemon.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"the daemon did not start (exit {daemon.poll()}); "
                                   f"see {log_path}")
            time.sleep(0.5)
        time.sleep(args.settle_seconds)
        baseline = _process_memory_mb(daemon.pid)["VmRSS"]
        threading.Thread(target=_sample_rss, args=(daemon.pid, time.monotonic(), timeline,
                                                   stop_sampling), daemon=True).start()
        round_s = _flood(endpoint, args, tally)
        after_attack = _process_memory_mb(daemon.pid)["VmRSS"]
        time.sleep(args.idle_seconds)
        memory = _process_memory_mb(daemon.pid)
        answer = _flood_status(endpoint, 10.0)
    finally:
        stop_sampling.set()
        daemon.terminate()
        try:
            daemon.wait(timeout=15)
        except subprocess.TimeoutExpired:
            daemon.kill()
            daemon.wait()
    with open(log_path, "rb") as f:
        log_text = f.read()
    shutil.rmtree(os.path.dirname(log_path), ignore_errors=True)
    peak = max([rss for _, rss in timeline] + [after_attack, memory["VmRSS"]])
    answered = answer is not None and answer.get("head") == "flood"
    return {
        "bench": "flood", "machine": machine(), "endpoint": endpoint,
        "attack": {"clients": args.clients, "queries_per_client": args.queries,
                   "payload_mb": args.mb, "rounds": args.rounds,
                   "query_timeout_s": args.timeout, "seconds_per_round": round_s},
        "replies": {k: tally[k] for k in ("ok", "error", "no_reply", "sessions_refused",
                                           "error_reply_bytes_max")},
        "reply_examples": tally["examples"],
        "rss_mb": {"baseline": round(baseline, 1), "peak": round(peak, 1),
                   "after_attack": round(after_attack, 1),
                   "after_idle": round(memory["VmRSS"], 1),
                   "idle_seconds": args.idle_seconds,
                   "peak_since_start_vmhwm": round(memory["VmHWM"], 1),
                   "what": "resident set of the headd run process, from /proc/<pid>/status",
                   "timeline_s_mb": timeline},
        "status_after": answered,
        "daemon_exit": daemon.returncode,
        "daemon_log": {"bytes": len(log_text), "tracebacks": log_text.count(b"Traceback")},
        "targets": {"rss_under_300_mb": peak < 300.0, "answers_status_after": answered},
    }


BENCHES["flood"] = bench_flood
