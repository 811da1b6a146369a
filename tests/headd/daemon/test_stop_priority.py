"""A stop is queued behind nothing (issue 28, defect 1 and Done-when 2): ``headd stop``
while a client floods the daemon with moves is answered within 0.3 s and the axes stop
within their deceleration, and stay stopped while the flood goes on (its moves, those
sent before the stop and those after, refused until it pauses). The daemon is the real
one on the trc driver over the pty simulator; the flood comes from a process of its own,
as a client's would."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import pytest

from headd.bench.stopflood import start_flood
from headd.bus import Client
from headd.config import parse_config
from headd.daemon import Daemon
from headd.drivers.clock import WALL_CLOCK
from headd.drivers.model import KIEL
from headd.sim.mechanics import SimHead
from headd.sim.pmac_server import PmacServer
from tests.conftest import POWER_ON, free_port


@pytest.fixture
def trc_daemon() -> Iterator[tuple[Daemon, SimHead, str]]:
    head = SimHead(KIEL, WALL_CLOCK, power_on_deg=POWER_ON)
    server = PmacServer(head, baudrate=115200)
    server.start()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    d = Daemon(parse_config({"motion": {"backend": "trc", "port": server.port,
                                        "timeout_s": 0.5},
                             "zenoh": {"listen": [endpoint]},
                             "daemon": {"explore_on_start": False},
                             "cameras": {"backend": "none"}}))
    thread = threading.Thread(target=d.run, daemon=True)
    thread.start()
    try:
        assert d.ready.wait(timeout=60), d.error
        yield d, head, endpoint
    finally:
        d.shutdown()
        thread.join(timeout=10)
        server.stop()


def true_pan(head: SimHead) -> tuple[float, bool]:
    """Where the simulated pan really is, and whether it moves."""
    with head.lock:
        head.update()
        axis = head.by_name["pan"]
        return axis.actual / axis.spec.counts_per_deg, axis.moving


def test_a_stop_halts_the_axes_at_once_while_a_client_floods_moves(trc_daemon):
    d, head, endpoint = trc_daemon
    # A client's 16 threads on one session, each sending pan to +60 and -60 in turn, no
    # wait, as fast as they can.
    flooder = start_flood(endpoint, 16)
    stopper = Client("sim", endpoint)
    try:
        deadline = time.monotonic() + 20
        while not true_pan(head)[1]:              # the flood has the head moving
            assert time.monotonic() < deadline, "the flood never moved the head"
            time.sleep(0.01)
        time.sleep(1.0)
        # The flood goes on through the stop and after it: a broken client's.
        t0 = time.monotonic()
        reply = stopper.call("stop", timeout_s=10)
        answered_s = time.monotonic() - t0
        assert reply["stopped"] and reply["sent"]
        assert answered_s < 0.3, f"the stop was answered after {answered_s:.3f} s"
        # Pan stops within its deceleration from full speed (90 deg/s at 360 deg/s^2:
        # 0.25 s), with room for a loaded machine, and stays where it stopped.
        while true_pan(head)[1]:
            assert time.monotonic() - t0 < 1.5, "pan still moves 1.5 s after the stop"
            time.sleep(0.005)
        held, _ = true_pan(head)
        time.sleep(1.0)
        pan, moving = true_pan(head)
        assert not moving and pan == pytest.approx(held, abs=0.01), (
            f"pan went on from {held:.2f} to {pan:.2f} after the stop: the flood's moves ran")
        assert flooder.poll() is None                   # flooding all along
        assert d.mode.value == "idle"
    finally:
        flooder.kill()
        flooder.wait(timeout=10)
        stopper.close()
