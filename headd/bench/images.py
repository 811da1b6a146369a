"""``headd bench images``: what headd's camera images cost the vergence loop. The loop
runs in real time on the simulated lab, paced by cameras at 25 fps, in rounds of a run
without images and a run with each camera's JPEG published on ``headd/bench/camera/<side>``
at ``--rate`` (the daemon's image sink, with the loop's joints for each frame) to a
subscriber in another process that decodes each one (and, with ``--page``, on
``@live/camera/<side>`` at the frame rate to ``headd web`` and the page open in a headless
chromium, as the daemon's); beside the loop rates, the images received and their size."""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
import urllib.request
from typing import Any

from headd.bench.common import ImageReceiver, end_process, free_endpoint, machine
from headd.bench.loop import _paced_run, with_and_without

HEAD = "bench"
FPS = 25.0


class HeaddImages:
    """A bus with headd's camera keys on it and a subscriber decoding the images in
    another process; :meth:`wrap` taps a camera as the daemon's are, :meth:`on_cycle`
    gives the sink each cycle's joints as the daemon's publisher does."""

    def __init__(self, rate_hz: float, page: bool = False) -> None:
        from headd.daemon.images import FrameJoints

        self.rate_hz = rate_hz
        self.frame_joints = FrameJoints()
        self.feed: Any = None
        self.page: OpenPage | None = None
        self._with_page = page

    def __enter__(self) -> HeaddImages:
        from headd.bus import Bus, BusSettings

        self.endpoint = free_endpoint()
        self.bus = Bus(HEAD, BusSettings(listen=(self.endpoint,)))
        self.bus.open()
        try:
            self.receiver = ImageReceiver(self.endpoint, f"headd/{HEAD}/camera/*", decode=True)
            if self._with_page:
                self.page = OpenPage(self.endpoint)
        except BaseException:
            self.__exit__()
            raise
        return self

    def wrap(self, cameras: Any) -> Any:
        from headd.bus.service import CAMERA_TOPICS, LIVE_CAMERA_TOPICS
        from headd.camerafeed import ImageFeed, TappedCamera
        from headd.config import CamerasSection
        from headd.daemon.images import CameraImages

        quality = CamerasSection().jpeg_quality
        sinks = [CameraImages(self.bus, HEAD, rate_hz, quality, self.frame_joints, dict,
                              wait_s=2.0 / FPS, topics=topics)         # no state here
                 for rate_hz, topics in ((self.rate_hz, CAMERA_TOPICS),
                                         (FPS, LIVE_CAMERA_TOPICS))]
        self.feed = ImageFeed(sinks, FPS)
        return TappedCamera(cameras, self.feed)

    def on_cycle(self, cycle: Any) -> None:
        self.frame_joints.add(cycle.exposure_s, cycle.joints)

    def __exit__(self, *exc: object) -> None:
        if self.page is not None:
            self.page.close()
        if hasattr(self, "receiver"):
            self.receiver.close()
        self.bus.close()


class OpenPage:
    """``headd web`` on the bench's bus, its page open in a headless chromium: what a
    person watching the head adds (the web's subscription and the browser's work)."""

    def __init__(self, endpoint: str) -> None:
        from headd.bench.common import free_endpoint as free
        from headd.web.browser import headless_chromium

        port = int(free().rsplit(":", 1)[1])
        self.url = f"http://127.0.0.1:{port}/"
        self.web = subprocess.Popen([sys.executable, "-m", "headd", "web", "--head", HEAD,
                                     "--connect", endpoint, "--port", str(port)],
                                    stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        self.browser: Any = None
        deadline = time.monotonic() + 20
        while not self._served():
            if self.web.poll() is not None or time.monotonic() > deadline:
                self.close()
                raise RuntimeError("headd web did not serve its page")
            time.sleep(0.1)
        self.browser = headless_chromium()
        self.browser.get(self.url)

    def _served(self) -> bool:
        try:
            with urllib.request.urlopen(self.url, timeout=1.0) as reply:
                return reply.status == 200
        except OSError:
            return False

    def shown(self, window: list[float]) -> dict[str, Any]:
        """The images the page showed within ``window`` (monotonic), per camera and
        second."""
        arrivals = self.browser.execute_script("return headd.arrivals;")
        begin, end = (time.time() - (time.monotonic() - t) for t in window)
        counts = {side: sum(1 for ms in times if begin <= ms / 1e3 <= end)
                  for side, times in arrivals.items()}
        return {"page_images_per_s_per_camera": round(sum(counts.values()) / 2 / (end - begin),
                                                      2),
                "page_images_during_the_loop": counts}

    def close(self) -> None:
        if self.browser is not None:
            self.browser.quit()
        end_process(self.web, 10.0)


def bench_images(args: argparse.Namespace) -> dict[str, Any]:
    def tapped() -> tuple[dict, dict[str, Any]]:
        with HeaddImages(args.rate, page=args.page) as images:
            run = _paced_run(FPS, "sim", None, args.cycles, args.unit, wrap=images.wrap,
                             on_cycle=images.on_cycle)
            received = images.receiver.received(run["fixations_window_s"],
                                                run["fixation_spans_s"])
            received["pairs_published"] = images.feed.published
            if images.page is not None:
                received.update(images.page.shown(run["fixations_window_s"]))
        return run, received

    compared = with_and_without(args.rounds, args.cycles, args.unit, FPS, tapped)
    return {"bench": "images", "machine": machine(), "fps": FPS, "image_rate_hz": args.rate,
            "page_open": args.page, "cycles_per_run": args.cycles, **compared}
