"""``headd bench images``: what headd's camera images cost the vergence loop. The loop
runs in real time on the simulated lab, paced by cameras at 25 fps, in rounds of a run
without images and a run with each camera's JPEG published on ``headd/bench/camera/<side>``
at ``--rate`` (the daemon's image sink, with the loop's joints for each frame) to a
subscriber in another process that decodes each one; beside the loop rates, the images
received and their size."""

from __future__ import annotations

import argparse
import statistics
from typing import Any

from headd.bench.common import ImageReceiver, free_endpoint, machine
from headd.bench.loop import _paced_run

HEAD = "bench"
FPS = 25.0


class HeaddImages:
    """A bus with headd's camera keys on it and a subscriber decoding the images in
    another process; :meth:`wrap` taps a camera as the daemon's are, :meth:`on_cycle`
    gives the sink each cycle's joints as the daemon's publisher does."""

    def __init__(self, rate_hz: float) -> None:
        from headd.daemon.images import FrameJoints

        self.rate_hz = rate_hz
        self.frame_joints = FrameJoints()
        self.feed: Any = None

    def __enter__(self) -> HeaddImages:
        from headd.bus import Bus, BusSettings

        self.endpoint = free_endpoint()
        self.bus = Bus(HEAD, BusSettings(listen=(self.endpoint,)))
        self.bus.open()
        self.receiver = ImageReceiver(self.endpoint, f"headd/{HEAD}/camera/*", decode=True)
        return self

    def wrap(self, cameras: Any) -> Any:
        from headd.camerafeed import ImageFeed, TappedCamera
        from headd.config import CamerasSection
        from headd.daemon.images import CameraImages

        sink = CameraImages(self.bus, HEAD, self.rate_hz, CamerasSection().jpeg_quality,
                            self.frame_joints, dict, wait_s=2.0 / FPS)    # no state here
        self.feed = ImageFeed([sink], FPS)
        return TappedCamera(cameras, self.feed)

    def on_cycle(self, cycle: Any) -> None:
        self.frame_joints.add(cycle.exposure_s, cycle.joints)

    def __exit__(self, *exc: object) -> None:
        self.receiver.close()
        self.bus.close()


def bench_images(args: argparse.Namespace) -> dict[str, Any]:
    rounds = []
    for _ in range(args.rounds):
        plain = _paced_run(FPS, "sim", None, args.cycles, args.unit)
        with HeaddImages(args.rate) as images:
            tapped = _paced_run(FPS, "sim", None, args.cycles, args.unit, wrap=images.wrap,
                                on_cycle=images.on_cycle)
            received = images.receiver.received(tapped["fixations_window_s"],
                                                tapped["fixation_spans_s"])
            received["pairs_published"] = images.feed.published
        rounds.append({"loop_hz_without": plain["loop_hz"], "loop_hz_with": tapped["loop_hz"],
                       "ratio": round(tapped["loop_hz"] / plain["loop_hz"], 3),
                       "work_ms_median_without": plain["work_ms_median"],
                       "work_ms_median_with": tapped["work_ms_median"], **received})
    ratios = [r["ratio"] for r in rounds]
    ratio = statistics.median(ratios)
    return {"bench": "images", "machine": machine(), "fps": FPS, "image_rate_hz": args.rate,
            "cycles_per_run": args.cycles, "rounds": rounds, "ratio": round(ratio, 3),
            "ratio_range": [min(ratios), max(ratios)],
            "targets": {"loop_rate_within_5_percent": abs(ratio - 1.0) <= 0.05}}
