"""A stop while a client floods the daemon with moves (issue 28, Done-when 2): how long
the stop takes to be answered and the axes to stop, and whether the flood moves them
again after it.

``headd bench stop [--trials N] [--threads N]`` runs, per trial, a
daemon on the trc driver over the pty simulator, a flooding client in a process of its
own (its threads on one session, each sending pan to +60 and -60 in turn, no wait, as fast
as they can, through the stop and after it), and a stop from another session; it prints
JSON. ``python -m headd.bench.stopflood flood ENDPOINT THREADS`` is that client (the
tests run it too).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import threading
import time
from typing import Any

FLOOD_TARGETS_DEG = (60.0, -60.0)


def flood(endpoint: str, threads: int, head: str = "sim") -> None:
    """The flooding client: never returns (it is killed)."""
    from headd.bus import Client
    from headd.bus.messages import encode

    client = Client(head, endpoint)
    moves = [encode({"axes": {"pan": deg}, "wait": False}) for deg in FLOOD_TARGETS_DEG]

    def send() -> None:
        k = 0
        while True:
            k += 1
            client.session.get(f"headd/{head}/cmd/move", payload=moves[k % len(moves)],
                               timeout=10, handler=lambda reply: None)
    for _ in range(threads):
        threading.Thread(target=send, daemon=True).start()
    print("flooding", flush=True)
    threading.Event().wait()


def start_flood(endpoint: str, threads: int) -> subprocess.Popen[str]:
    """The flooding client in a process of its own, once it floods."""
    proc = subprocess.Popen([sys.executable, "-m", "headd.bench.stopflood", "flood", endpoint,
                             str(threads)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    if proc.stdout.readline() != "flooding\n":
        proc.kill()
        raise RuntimeError("the flooding client did not start")
    return proc


def _trial(threads: int) -> dict[str, Any]:
    from headd.bench.common import free_endpoint
    from headd.bus import Client
    from headd.config import parse_config
    from headd.daemon import Daemon
    from headd.drivers.clock import WALL_CLOCK
    from headd.drivers.model import KIEL
    from headd.sim.mechanics import SimHead
    from headd.sim.pmac_server import PmacServer

    head = SimHead(KIEL, WALL_CLOCK)
    pan = head.by_name["pan"]

    def true_pan() -> tuple[float, bool]:
        with head.lock:
            head.update()
            return pan.actual / pan.spec.counts_per_deg, pan.moving

    endpoint = free_endpoint()
    with PmacServer(head, baudrate=115200) as server:
        d = Daemon(parse_config({"motion": {"backend": "trc", "port": server.port},
                                 "zenoh": {"listen": [endpoint]},
                                 "daemon": {"explore_on_start": False},
                                 "cameras": {"backend": "none"}}))
        runner = threading.Thread(target=d.run, daemon=True)
        runner.start()
        flooder = None
        stopper = None
        try:
            if not d.ready.wait(timeout=60) or d.bus is None:
                raise RuntimeError(f"the daemon did not start: {d.error}")
            stopper = Client("sim", endpoint)
            t0 = time.monotonic()
            stopper.call("stop", timeout_s=10)      # the baseline: a stop with no flood
            idle_s = time.monotonic() - t0
            flooder = start_flood(endpoint, threads)
            time.sleep(2.0)
            t0 = time.monotonic()
            reply = stopper.call("stop", timeout_s=10)
            answered_s = time.monotonic() - t0
            at_stop = true_pan()[0]
            while true_pan()[1] and time.monotonic() - t0 < 10:
                time.sleep(0.002)
            stopped_s = time.monotonic() - t0
            held = true_pan()[0]
            time.sleep(1.0)
            return {"answered_s": round(answered_s, 4), "was": reply.get("was"),
                    "answered_idle_s": round(idle_s, 4),
                    "stopped_s": round(stopped_s, 4),
                    "deg_after_stop": round(abs(held - at_stop), 3),
                    "deg_moved_1s_later": round(abs(true_pan()[0] - held), 3),
                    "refused_by_the_dispatcher": d.bus.dispatcher.refused}
        finally:
            if flooder is not None:
                flooder.kill()
                flooder.wait(timeout=10)
            if stopper is not None:
                stopper.close()
            d.shutdown()
            runner.join(timeout=10)


def measure(trials: int, threads: int) -> dict[str, Any]:
    """``trials`` trials, each figure's median and largest beside them all."""
    from headd.bench.common import machine

    runs = [_trial(threads) for _ in range(trials)]
    figures = {key: {"median": statistics.median(r[key] for r in runs),
                     "max": max(r[key] for r in runs)}
               for key in ("answered_s", "answered_idle_s", "stopped_s", "deg_after_stop",
                           "deg_moved_1s_later")}
    return {"bench": "stopflood", "threads": threads, "trials": trials, **figures,
            "runs": runs, "machine": machine()}


def bench_stop(args: argparse.Namespace) -> dict[str, Any]:
    """``headd bench stop``."""
    return measure(args.trials, args.threads)


def main(argv: list[str] | None = None) -> int:
    """The flooding client, in a process of its own."""
    parser = argparse.ArgumentParser(prog="python -m headd.bench.stopflood")
    sub = parser.add_subparsers(dest="what", required=True)
    f = sub.add_parser("flood")
    f.add_argument("endpoint")
    f.add_argument("threads", type=int)
    args = parser.parse_args(argv)
    flood(args.endpoint, args.threads)
    return 0


if __name__ == "__main__":
    sys.exit(main())
