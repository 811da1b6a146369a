"""``headd bench …``: performance figures as JSON, each beside a baseline from the same run."""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from headd.drivers import pmac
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


class _TimedGrabs:
    """A stereo camera whose every grab is timed (wall seconds, in ``seconds``)."""

    def __init__(self, cameras: Any) -> None:
        self._cameras = cameras
        self.seconds: list[float] = []

    def grab(self) -> Any:
        t0 = time.perf_counter()
        frame = self._cameras.grab()
        self.seconds.append(time.perf_counter() - t0)
        return frame

    def __getattr__(self, name: str) -> Any:
        return getattr(self._cameras, name)


def _gaze_points(explorer: Any) -> Iterator[dict[str, float]]:
    """Saccades to the gaze points of the lab, view after view as an exploration makes
    them, round after round."""
    from headd.control import saccade

    while True:
        found = False
        for pan in explorer.view_azimuths():
            explorer.look(pan)
            for cand in explorer.gaze_candidates():
                plan = saccade(explorer.model, explorer.joints(), cand.direction)
                if plan is not None:
                    found = True
                    yield plan
        if not found:
            raise RuntimeError("no gaze point in any view to fixate")


@dataclass
class _LoopTimes:
    cycles: list[tuple[Any, float]] = field(default_factory=list)  # record, its grab's s
    grabs_s: list[float] = field(default_factory=list)             # every grab of the loop
    loop_s: float = 0.0                                             # wall time in the loop
    failed: int = 0                                                 # fixations that failed


def _timed_fixations(rig: Any, cycles: int) -> _LoopTimes:
    """Fixations until at least ``cycles`` vergence cycles have run, timed (after one
    that is not)."""
    from headd.control import FixationFailed
    from headd.explorer import Explorer, ExploreSettings

    camera = _TimedGrabs(rig.cameras)
    records: list[Any] = []
    explorer = Explorer(rig.motion, camera, rig.model, rig.clock, ExploreSettings(),
                        on_cycle=records.append)
    times = _LoopTimes()
    warm_up = True                 # the first fixation warms OpenCV's and numpy's caches
    for plan in _gaze_points(explorer):
        if len(times.grabs_s) >= cycles:
            break
        try:
            explorer.move_and_settle(plan)
        except FixationFailed:
            continue
        loop = explorer.vergence_loop()
        records.clear()
        camera.seconds.clear()
        t0 = time.perf_counter()
        try:
            loop.run()
        except FixationFailed:
            times.failed += 0 if warm_up else 1
        if warm_up:
            warm_up = False
            continue
        times.loop_s += time.perf_counter() - t0
        # One grab a cycle; a cycle that failed before its record (the levels disagreed)
        # grabbed last.
        times.cycles += zip(records, camera.seconds)
        times.grabs_s += camera.seconds
    return times


def bench_loop(args: argparse.Namespace) -> dict[str, Any]:
    """Vergence control cycles per second on the simulated head, in the loop the daemon
    runs: fixations of the lab (a saccade to each gaze point of each view, then the loop
    from the coarsest level down until it converges), at least ``--cycles`` cycles in
    all. Each cycle grabs a newly rendered pair, reads the axes, measures Dc, applies the
    control law and commands the left axis. Rendering included: the loop's wall time;
    excluded: less the time its grabs took. By level: the loop's own record of each
    cycle's work (grab, state read, Dc, control law), its grab subtracted."""
    from headd.control import VergenceLoop
    from headd.simrig import SimRig

    with SimRig.build("lab") as rig:
        times = _timed_fixations(rig, args.cycles)
        top = VergenceLoop(rig.motion, rig.cameras, rig.model, rig.clock).coarsest_level
    n = len(times.grabs_s)
    excluded = n / (times.loop_s - sum(times.grabs_s))
    included = n / times.loop_s
    levels = range(top, -1, -1)
    by_level: dict[int, list[float]] = {level: [] for level in levels}
    runs: list[list[Any]] = []
    for record, grab_s in times.cycles:
        by_level[record.step.level].append(record.work_s - grab_s)
        if record.index == 1:
            runs.append([])
        runs[-1].append(record)
    shown = next((run for run in runs if run[-1].step.converged), runs[0])
    return {"bench": "loop", "machine": machine(), "cycles": n,
            "fixations": len(runs), "fixations_failed": times.failed,
            # The levels of the first fixation that converged, cycle by cycle.
            "level_schedule": [r.step.level for r in shown],
            "cycles_by_level": {str(level): len(by_level[level]) for level in levels},
            "cycles_per_s_rendering_excluded": round(excluded, 1),
            "cycles_per_s_rendering_included": round(included, 1),
            "ms_per_cycle_by_level_rendering_excluded": {
                str(level): round(statistics.median(by_level[level]) * 1e3, 3)
                if by_level[level] else None for level in levels},
            "render_ms_per_pair": round(statistics.median(times.grabs_s) * 1e3, 3),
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
def bench_soak(args: argparse.Namespace) -> dict[str, Any]:
    """The daemon against the misbehaving simulator, under attack (headd.soak)."""
    from headd.soak import bench_soak as soak

    return soak(args)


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
