"""``headd bench serial``: full state reads per second over the simulated line, beside the
line's own limit."""

from __future__ import annotations

import argparse
import time
from typing import Any

from headd.bench.common import machine
from headd.drivers.clock import WALL_CLOCK
from headd.drivers.model import KIEL
from headd.drivers.trc import TrcController
from headd.sim.mechanics import SimHead
from headd.sim.pmac_server import PmacServer


def bench_serial(args: argparse.Namespace) -> dict[str, Any]:
    """Full four-axis state reads per second over the pty at each baud rate, beside the
    line's own limit for the same bytes (request and reply, 10 bits a byte, half duplex)."""
    results = []
    for baud in args.baud:
        head = SimHead(KIEL, WALL_CLOCK, unit=args.unit)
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
