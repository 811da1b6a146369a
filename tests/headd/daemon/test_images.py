"""The cameras on the bus (issue 19): each camera's JPEG on ``headd/{head}/camera/<side>`` at
``cameras.publish_hz``, its exposure and joints in the attachment, received by a real
Zenoh subscriber of a daemon on the simulator."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import cv2
import numpy as np
import pytest

from headd.bus import Client
from headd.config import ConfigError, parse_config
from headd.daemon import Daemon
from tests.conftest import free_port

HEAD = "sim"
RATE_HZ = 5.0


def start(publish_hz: float) -> tuple[Daemon, threading.Thread, str]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    config = parse_config({"zenoh": {"listen": [endpoint]},
                           "daemon": {"explore_on_start": False},
                           "cameras": {"publish_hz": publish_hz}})
    daemon = Daemon(config)
    thread = threading.Thread(target=daemon.run, daemon=True)
    thread.start()
    assert daemon.ready.wait(timeout=60), daemon.error
    return daemon, thread, endpoint


@pytest.fixture
def running() -> Iterator[tuple[Daemon, str]]:
    daemon, thread, endpoint = start(RATE_HZ)
    yield daemon, endpoint
    daemon.shutdown()
    thread.join(timeout=10)


class Images:
    """Every image of both cameras and every sample of some JSON keys, as they come."""

    def __init__(self, client: Client, keys: tuple[str, ...] = (), live: bool = False) -> None:
        self.lock = threading.Lock()
        self.images: dict[str, list[tuple[float, bytes, dict]]] = {"left": [], "right": []}
        self.json: dict[str, list[dict]] = {key: [] for key in keys}
        self.subscribers = [client.subscribe_images(side, self._taker(side), live=live)
                            for side in ("left", "right")]
        self.subscribers += [client.subscribe(f"headd/{HEAD}/{key}", self._json)
                             for key in keys]

    def _taker(self, side: str):
        def take(jpeg: bytes, metadata: dict) -> None:
            with self.lock:
                self.images[side].append((time.monotonic(), jpeg, metadata))
        return take

    def _json(self, key: str, message: dict) -> None:
        with self.lock:
            self.json[key.removeprefix(f"headd/{HEAD}/")].append(message)

    def of(self, side: str) -> list[tuple[float, bytes, dict]]:
        with self.lock:
            return list(self.images[side])

    def close(self) -> None:
        for s in self.subscribers:
            s.undeclare()


def test_both_cameras_at_the_rate_with_the_joints_of_the_state_at_rest(running):
    daemon, endpoint = running
    client = Client(HEAD, endpoint)
    seen = Images(client, ("state",))
    try:
        time.sleep(0.5)                          # the subscription propagates
        began = time.monotonic()
        time.sleep(2.0)
        ended = time.monotonic()
        time.sleep(0.3)                          # what was on its way
    finally:
        seen.close()
        client.close()
    camera = daemon.model.camera
    states = seen.json["state"]
    assert states, "no state"
    at_rest = {n: a["position_deg"] for n, a in states[-1]["axes"].items()}
    for side in ("left", "right"):
        images = [i for i in seen.of(side) if began <= i[0] <= ended]
        # About RATE_HZ a second over the span: a generous tolerance (a shared machine).
        assert 0.5 * RATE_HZ * 2.0 <= len(images) <= 1.5 * RATE_HZ * 2.0 + 1, len(images)
        for _, jpeg, meta in images:
            pixels = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_UNCHANGED)
            assert pixels.shape == (camera.height, camera.width)
            assert meta["schema"] == "headd/camera-image/1" and meta["side"] == side
            assert (meta["width"], meta["height"]) == (camera.width, camera.height)
            assert meta["joints_from"] == "state"
            assert meta["joints_deg"] == pytest.approx(at_rest, abs=1e-6)
            assert abs(meta["stamp"] - time.time()) < 30
        sequences = [meta["sequence"] for _, _, meta in images]
        assert sequences == sorted(set(sequences))           # a new pair each time
    # The two sides of a pair: one sequence, one set of joints.
    lefts = {m["sequence"]: m for _, _, m in seen.of("left")}
    pairs = [(lefts[m["sequence"]], m) for _, _, m in seen.of("right") if m["sequence"] in lefts]
    assert pairs and all(a["joints_deg"] == b["joints_deg"] for a, b in pairs)


def test_a_fixations_images_carry_the_loops_joints_at_their_exposure(running):
    _, endpoint = running
    client = Client(HEAD, endpoint)
    seen = Images(client, ("vergence",))
    try:
        time.sleep(0.5)
        reply = client.call("fixate", {"azimuth_deg": 17.0, "elevation_deg": 0.0},
                            timeout_s=60.0)
        assert reply["ok"], reply
        time.sleep(0.3)
    finally:
        seen.close()
        client.close()
    cycles = [m for m in seen.json["vergence"] if m["exposure_t"] is not None]
    of_loop = [meta for _, _, meta in seen.of("right") if meta["joints_from"] == "loop"]
    assert cycles and of_loop
    for meta in of_loop:
        # Each side's wall clock converted from the monotonic one at its own moment.
        (cycle,) = [c for c in cycles if abs(c["exposure_t"] - meta["stamp"]) < 1e-3]
        assert meta["joints_deg"] == pytest.approx(cycle["joints_deg"], abs=1e-6)


def test_no_images_at_publish_hz_0():
    daemon, thread, endpoint = start(0.0)
    client = Client(HEAD, endpoint)
    try:
        seen = Images(client)
        time.sleep(1.5)
        seen.close()
        assert seen.of("left") == [] and seen.of("right") == []
        assert client.call("status")["ok"]      # the daemon was there, serving
    finally:
        client.close()
        daemon.shutdown()
        thread.join(timeout=10)


def test_the_live_images_come_at_the_frame_rate_whatever_publish_hz():
    """Issue 32, item 1: ``@live/camera/<side>`` (what headd web's pages take) at the
    cameras' 25 fps with cameras.publish_hz 0, each with its metadata."""
    daemon, thread, endpoint = start(0.0)
    client = Client(HEAD, endpoint)
    try:
        seen = Images(client, live=True)
        time.sleep(0.5)                          # the subscription propagates
        t0 = time.monotonic()
        time.sleep(3.0)
        seen.close()
        for side in ("left", "right"):
            images = [(t, meta) for t, _, meta in seen.of(side) if t >= t0]
            rate = len(images) / 3.0
            # 25 a second idle; a loaded machine's feed grabs fewer, never 0 nor 5.
            assert rate > 2 * RATE_HZ, (side, rate)
            assert all(meta["width"] == 512 and meta["side"] == side for _, meta in images)
    finally:
        client.close()
        daemon.shutdown()
        thread.join(timeout=10)


def test_a_subscriber_to_everything_of_the_head_does_not_make_it_encode_the_live_images():
    """``headd watch`` and ``headd record`` subscribe to ``headd/<head>/**``: that once
    matched the live keys too, and the daemon then encoded both cameras at the frame rate
    for them (the verbatim ``@live`` chunk is out of every ``**``'s reach)."""
    daemon, thread, endpoint = start(RATE_HZ)
    client = Client(HEAD, endpoint)
    try:
        keys: list[str] = []
        everything = client.session.declare_subscriber(f"headd/{HEAD}/**",
                                                       lambda s: keys.append(str(s.key_expr)))
        time.sleep(1.5)
        assert not daemon.state.bus.matching("@live/camera/left")
        assert f"headd/{HEAD}/camera/left" in keys and not [k for k in keys if "live" in k]
        live = client.session.declare_subscriber(f"headd/{HEAD}/@live/camera/left",
                                                 lambda s: None)
        deadline = time.monotonic() + 5
        while not daemon.state.bus.matching("@live/camera/left"):
            assert time.monotonic() < deadline, "a subscriber by name does not match"
            time.sleep(0.05)
        live.undeclare()
        everything.undeclare()
    finally:
        client.close()
        daemon.shutdown()
        thread.join(timeout=10)


def test_a_rate_above_the_frame_rate_is_refused():
    with pytest.raises(ConfigError, match=r"cameras.publish_hz = 30 is above the frame rate"):
        parse_config({"cameras": {"publish_hz": 30.0, "fps": 25.0}})
    assert parse_config({"cameras": {"publish_hz": 25.0}}).cameras.publish_hz == 25.0

