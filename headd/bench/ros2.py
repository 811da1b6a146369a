"""``headd bench ros2``: what the daemon's ROS 2 images cost its vergence loop. The loop
runs in real time on the simulated lab, paced by cameras at 25 fps, in rounds of a run
without ROS 2 output and a run with each frame's pair published as JPEG (and
camera_info) at ``--image-rate`` to a subscriber in another process, as the daemon does
with [ros2] enabled; beside the loop rates, the images received and the encoding time."""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from typing import Any

from headd.bench.common import free_endpoint, machine
from headd.bench.loop import _paced_run

_RECEIVER = """
import json, sys, time, zenoh
endpoint = sys.argv[1]
cfg = zenoh.Config()
cfg.insert_json5("mode", '"peer"')
cfg.insert_json5("scouting/multicast/enabled", "false")
cfg.insert_json5("scouting/delay", "0")
cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
got = {"times": [], "bytes": 0}
def on(sample):
    got["times"].append(time.monotonic())
    got["bytes"] += len(sample.payload.to_bytes())
with zenoh.open(cfg) as s:
    sub = s.declare_subscriber("0/headd/bench/*/image_raw/compressed/**", on)
    print("READY", flush=True)
    sys.stdin.readline()
print(json.dumps(got), flush=True)
"""


class Ros2Images:
    """A bus with the daemon's ROS 2 node on it, and a subscriber to its compressed
    images in another process; :meth:`wrap` taps a camera as the daemon's are."""

    def __init__(self, rate_hz: float, quality: int = 90) -> None:
        self.rate_hz = rate_hz
        self.quality = quality
        self.feed: Any = None

    def __enter__(self) -> Ros2Images:
        from headd.bus import Bus, BusSettings
        from headd.drivers.model import KIEL
        from headd.ros2.output import Ros2Output

        endpoint = free_endpoint()
        self.bus = Bus("bench", BusSettings(listen=(endpoint,)))
        self.bus.open()
        self.output = Ros2Output(self.bus, KIEL, 0, "/headd/bench")
        self.output.open()
        self.receiver = subprocess.Popen([sys.executable, "-c", _RECEIVER, endpoint],
                                         stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                         text=True)
        assert self.receiver.stdout is not None
        if self.receiver.stdout.readline().strip() != "READY":
            raise RuntimeError("the image subscriber did not start")
        time.sleep(0.5)                          # its subscription propagates
        return self

    def wrap(self, cameras: Any) -> Any:
        from headd.drivers.model import KIEL
        from headd.ros2.images import ImageFeed, TappedCamera

        self.feed = ImageFeed(self.output, KIEL.camera, self.rate_hz, self.quality, 25.0)
        return TappedCamera(cameras, self.feed)

    def received(self, window: list[float], spans: list[list[float]]) -> dict[str, Any]:
        """What the subscriber got while the loop ran (``window``, monotonic: both
        processes' clock), and within its fixations' ``spans`` (from their first cycle to
        their last, the saccades between them left out)."""
        assert self.receiver.stdin is not None and self.receiver.stdout is not None
        self.receiver.stdin.write("\n")
        self.receiver.stdin.flush()
        got = json.loads(self.receiver.stdout.readline())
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
                "pairs_published": self.feed.published if self.feed else 0}

    def __exit__(self, *exc: object) -> None:
        self.receiver.kill()
        self.receiver.wait()
        self.bus.close()


def _jpeg_ms(quality: int, repeats: int = 50) -> float:
    """The median time to encode one 512x480 grey frame of the lab as JPEG."""
    import cv2

    from headd.simrig import SimRig

    with SimRig.build("lab") as rig:
        image = rig.cameras.grab().left
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, quality])
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3


def bench_ros2(args: argparse.Namespace) -> dict[str, Any]:
    rounds = []
    for _ in range(args.rounds):
        plain = _paced_run(25.0, "sim", None, args.cycles, args.unit)
        with Ros2Images(args.image_rate) as images:
            tapped = _paced_run(25.0, "sim", None, args.cycles, args.unit, wrap=images.wrap)
            received = images.received(tapped["fixations_window_s"],
                                       tapped["fixation_spans_s"])
        rounds.append({"loop_hz_without": plain["loop_hz"], "loop_hz_with": tapped["loop_hz"],
                       "ratio": round(tapped["loop_hz"] / plain["loop_hz"], 3),
                       "work_ms_median_without": plain["work_ms_median"],
                       "work_ms_median_with": tapped["work_ms_median"], **received})
    ratios = [r["ratio"] for r in rounds]
    ratio = statistics.median(ratios)
    return {"bench": "ros2", "machine": machine(), "fps": 25.0,
            "image_rate_hz": args.image_rate, "cycles_per_run": args.cycles,
            "rounds": rounds, "ratio": round(ratio, 3), "ratio_range": [min(ratios), max(ratios)],
            "jpeg_ms_per_image": round(_jpeg_ms(90), 2),
            "targets": {"loop_rate_within_5_percent": abs(ratio - 1.0) <= 0.05}}
