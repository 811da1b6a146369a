"""``headd bench …``: performance figures as JSON, each beside a baseline from the same
run. One module a bench, named in :data:`BENCHES` and imported only when it runs."""

from __future__ import annotations

import argparse
import importlib
from typing import Any

# name: (module, function)
BENCHES: dict[str, tuple[str, str]] = {
    "serial": ("headd.bench.serial", "bench_serial"),
    "vision": ("headd.bench.vision", "bench_vision"),
    "loop": ("headd.bench.loop", "bench_loop"),
    "bus": ("headd.bench.bus", "bench_bus"),
    "flood": ("headd.bench.flood", "bench_flood"),
    "soak": ("headd.bench.soak", "bench_soak"),
    "calibration": ("headd.bench.calibration", "bench_calibration"),
    "ros2": ("headd.bench.ros2", "bench_ros2"),
    "images": ("headd.bench.images", "bench_images"),
    "web": ("headd.bench.web", "bench_web"),
    "stop": ("headd.bench.stopflood", "bench_stop"),
}


def run_bench(name: str, args: argparse.Namespace) -> dict[str, Any]:
    """Run the bench ``name`` with its command-line ``args``: its figures."""
    module, function = BENCHES[name]
    bench = getattr(importlib.import_module(module), function)
    return bench(args)
