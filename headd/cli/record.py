"""``headd record OUT``: what a running daemon publishes, into a ROS 2 bag (MCAP), until
Ctrl-C, SIGTERM, ``--seconds`` or the daemon's end; a progress line on stderr."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from typing import Any

from headd.cli.options import client_of, client_options
from headd.cli.output import fail

PROGRESS_PERIOD_S = 1.0
GRACE_S = 0.5


def cmd_record(args: argparse.Namespace) -> int:
    from headd.ros2.bag import BagError, BagWriter, repair
    from headd.ros2.record import Recording, RecordSettings

    if args.repair:
        path, count = repair(args.out)
        print(f"wrote {path}: {count} messages recovered; the original as it was: "
              f"{path}.killed")
        return 0
    wait_s = max(2.0, args.wait)
    client = client_of(args, wait_s)
    try:
        if not client.wait_alive(max(args.timeout, args.wait)):
            return fail("record", f"no daemon {args.head!r} at {args.connect}: nothing to "
                        "record (is headd run running, with this head.name?)")
        try:
            bag = BagWriter(args.out)
        except BagError as err:
            return fail("record", str(err))
        recording = Recording(client, bag, RecordSettings(args.head, args.domain_id,
                                                          args.namespace or "", args.images))
        done = threading.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: done.set())
        try:
            recording.start()
            _wait(recording, done, args.seconds)
        finally:
            recording.stop()
    finally:
        client.close()
    counts = bag.counts
    print(f"wrote {bag.path}: {bag.messages} messages on {len(counts)} topics, "
          f"{bag.bytes / 1e6:.1f} MB"
          + ("; the daemon went away" if recording.gone.is_set() else ""))
    for topic in sorted(counts):
        print(f"  {topic}: {counts[topic]}")
    if recording.ros_messages == 0:
        print("  (no ROS 2 topic: is [ros2] enabled on the daemon, with this domain_id and "
              "namespace?)")
    return 0


def _wait(recording: Any, done: threading.Event, seconds: float | None) -> None:
    """Until ``done``, the daemon's end or ``seconds``, the progress on stderr."""
    import time

    deadline = None if seconds is None else time.monotonic() + seconds
    tty = sys.stderr.isatty()
    while not done.is_set() and not recording.gone.is_set():
        if deadline is not None and time.monotonic() >= deadline:
            break
        wait = PROGRESS_PERIOD_S if deadline is None else min(
            PROGRESS_PERIOD_S, max(0.0, deadline - time.monotonic()))
        done.wait(wait)
        sys.stderr.write(("\r" if tty else "") + recording.progress() + ("" if tty else "\n"))
        sys.stderr.flush()
    if recording.gone.is_set():
        # The token's going can overtake the last samples (declarations travel ahead of
        # data): take what is still on its way.
        time.sleep(GRACE_S)
    if tty:
        sys.stderr.write("\n")


def add_commands(sub: Any) -> None:
    p = sub.add_parser("record", help="record what a running daemon publishes into a ROS 2 "
                       "bag (MCAP): its JSON topics and its ROS 2 topics",
                       description="Record a running daemon into a ROS 2 bag directory OUT "
                       "(metadata.yaml and an MCAP file, read by ros2 bag, Foxglove and "
                       "rosbags) until Ctrl-C, SIGTERM, --seconds or the daemon's end. "
                       "headd's JSON keys are topics /headd/<head>/... of std_msgs/msg/String; "
                       "the ROS 2 topics need [ros2] enabled on the daemon.")
    p.add_argument("out", metavar="OUT", help="the bag directory to write (must not exist)")
    p.add_argument("--images", action="store_true", help="also every frame the control loop "
                   "grabs, whole (<side>/image_raw): what headd explore --replay needs; "
                   "about 12 MB/s at 25 Hz")
    p.add_argument("--seconds", type=float, help="stop after this long")
    p.add_argument("--repair", action="store_true", help="instead: make the bag OUT of a "
                   "recorder that was killed (SIGKILL, a crash) readable: every whole chunk "
                   "of it, all but the last MiB or so; the original kept as OUT.killed")
    p.add_argument("--wait", type=float, default=0.0, metavar="SECONDS",
                   help="wait up to this long for the daemon to come up (to record a "
                   "headd run --once from its start)")
    p.add_argument("--domain-id", type=int, default=0, help="the daemon's ros2.domain_id")
    p.add_argument("--namespace", help="the daemon's ros2.namespace (default /headd/<head>)")
    client_options(p, 5.0)
    p.set_defaults(func=cmd_record)
