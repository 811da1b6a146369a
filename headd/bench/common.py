"""What every bench reports beside its figures, and how they are taken."""

from __future__ import annotations

import json
import os
import platform
import socket
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any


def machine() -> dict[str, Any]:
    """The machine the figures were measured on."""
    return {"python": platform.python_version(), "machine": platform.machine(),
            "cpus": os.cpu_count(), "processor": platform.processor() or platform.machine()}


def median_ms(fn: Callable[[], object], repeats: int) -> float:
    """The median of ``repeats`` timed calls of ``fn``, in ms, after one untimed call."""
    fn()                                   # warm caches, pools, OpenCV's first-call setup
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return round(statistics.median(times) * 1e3, 3)


def interleaved_ms(fns: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    """Each function's median of ``repeats`` timed calls, in ms, the calls taken in turn
    (one of each, then again) after one untimed call of each: what the machine does
    meanwhile (another process, the CPU's clock) then weighs on all of them alike,
    where one function's whole series after another's may meet other conditions."""
    for fn in fns.values():
        fn()
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return {name: round(statistics.median(t) * 1e3, 3) for name, t in times.items()}


def end_process(process: subprocess.Popen[Any], timeout_s: float = 15.0) -> None:
    """``process`` ended: SIGTERM, and SIGKILL if it has not exited within ``timeout_s``."""
    process.terminate()
    try:
        process.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


def free_endpoint() -> str:
    """A Zenoh endpoint on a loopback TCP port that was free a moment ago."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{sock.getsockname()[1]}"


def process_memory_mb(pid: int | str = "self") -> dict[str, float]:
    """VmRSS (now) and VmHWM (its peak so far) of a process, in MB, from
    /proc/<pid>/status."""
    found: dict[str, float] = {}
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            key = line.split(":", 1)[0]
            if key in ("VmRSS", "VmHWM"):
                found[key] = int(line.split()[1]) / 1024.0
    return found


_RECEIVER = """
import json, sys, time, zenoh
endpoint, keyexpr, decode = sys.argv[1], sys.argv[2], sys.argv[3] == "jpeg"
if decode:
    import cv2, numpy as np
cfg = zenoh.Config()
cfg.insert_json5("mode", '"peer"')
cfg.insert_json5("scouting/multicast/enabled", "false")
cfg.insert_json5("scouting/delay", "0")
cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
got = {"times": [], "bytes": 0, "shapes": [], "undecodable": 0}
def on(sample):
    data = sample.payload.to_bytes()
    got["times"].append(time.monotonic())
    got["bytes"] += len(data)
    if decode:
        pixels = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        if pixels is None:
            got["undecodable"] += 1
        elif list(pixels.shape) not in got["shapes"]:
            got["shapes"].append(list(pixels.shape))
with zenoh.open(cfg) as s:
    sub = s.declare_subscriber(keyexpr, on)
    print("READY", flush=True)
    sys.stdin.readline()
print(json.dumps(got), flush=True)
"""


class ImageReceiver:
    """A subscriber to ``keyexpr`` in another process (``decode``: each sample decoded as
    a JPEG there, as a viewer would); :meth:`received` ends it and says what came."""

    def __init__(self, endpoint: str, keyexpr: str, decode: bool) -> None:
        self.process = subprocess.Popen([sys.executable, "-c", _RECEIVER, endpoint, keyexpr,
                                         "jpeg" if decode else "none"],
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                        text=True)
        assert self.process.stdout is not None
        if self.process.stdout.readline().strip() != "READY":
            raise RuntimeError("the image subscriber did not start")
        time.sleep(0.5)                          # its subscription propagates

    def received(self, window: list[float], spans: list[list[float]]) -> dict[str, Any]:
        """What the subscriber got while the loop ran (``window``, monotonic: both
        processes' clock), and within its fixations' ``spans`` (from their first cycle to
        their last, the saccades between them left out)."""
        assert self.process.stdin is not None and self.process.stdout is not None
        self.process.stdin.write("\n")
        self.process.stdin.flush()
        got = json.loads(self.process.stdout.readline())
        begin, end = window
        during = [t for t in got["times"] if begin <= t <= end]
        in_spans = sum(1 for t in got["times"] for a, b in spans if a <= t <= b)
        spans_s = sum(b - a for a, b in spans)
        return {"images": len(got["times"]), "images_during_the_loop": len(during),
                "images_per_s_per_camera_in_fixations": round(in_spans / 2 / spans_s, 2)
                if spans_s > 0 else None,
                "loop_seconds": round(end - begin, 2),
                "images_per_s_per_camera": round(len(during) / 2 / (end - begin), 2),
                "kb_per_image": round(got["bytes"] / max(1, len(got["times"])) / 1e3, 1),
                "decoded_shapes": got["shapes"], "undecodable": got["undecodable"]}

    def close(self) -> None:
        self.process.kill()
        self.process.wait()
