"""``headd bench ros2``: what the daemon's ROS 2 images cost its vergence loop. The loop
runs in real time on the simulated lab, paced by cameras at 25 fps, in rounds of a run
without ROS 2 output and a run with each frame's pair published as JPEG (and
camera_info) at ``--image-rate`` to a subscriber in another process, as the daemon does
with [ros2] enabled; beside the loop rates, the images received and the encoding time."""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

from headd.bench.common import ImageReceiver, free_endpoint, machine
from headd.bench.loop import _paced_run, with_and_without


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
        self.receiver = ImageReceiver(endpoint, "0/headd/bench/*/image_raw/compressed/**",
                                      decode=False)
        return self

    def wrap(self, cameras: Any) -> Any:
        from headd.camerafeed import ImageFeed, TappedCamera
        from headd.drivers.model import KIEL
        from headd.ros2.images import Ros2ImageSink

        sink = Ros2ImageSink(self.output, KIEL.camera, self.rate_hz, self.quality)
        self.feed = ImageFeed([sink], 25.0)
        return TappedCamera(cameras, self.feed)

    def received(self, window: list[float], spans: list[list[float]]) -> dict[str, Any]:
        """What the subscriber got (:meth:`ImageReceiver.received`), and the pairs
        published."""
        got = self.receiver.received(window, spans)
        for key in ("decoded_shapes", "undecodable"):     # CDR, not decoded
            del got[key]
        return {**got, "pairs_published": self.feed.published if self.feed else 0}

    def __exit__(self, *exc: object) -> None:
        self.receiver.close()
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
    def tapped() -> tuple[dict, dict[str, Any]]:
        with Ros2Images(args.image_rate) as images:
            run = _paced_run(25.0, "sim", None, args.cycles, args.unit, wrap=images.wrap)
            received = images.received(run["fixations_window_s"], run["fixation_spans_s"])
        return run, received

    compared = with_and_without(args.rounds, args.cycles, args.unit, 25.0, tapped)
    targets = compared.pop("targets")
    return {"bench": "ros2", "machine": machine(), "fps": 25.0,
            "image_rate_hz": args.image_rate, "cycles_per_run": args.cycles, **compared,
            "jpeg_ms_per_image": round(_jpeg_ms(90), 2), "targets": targets}
