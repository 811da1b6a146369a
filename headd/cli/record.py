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
    from headd.ros2.bag import BagWriter, repair
    from headd.ros2.record import Recording, RecordSettings

    if args.repair:
        path, count = repair(args.out)
        print(f"wrote {path}: {count} messages recovered; the original as it was: "
              f"{path}.killed")
        return 0
    settings = RecordSettings(args.head, args.domain_id, args.namespace or "", args.images)
    wait_s = max(2.0, args.wait)
    if args.wait > 0:
        # Up and looking: a daemon started now is recorded from its start (homing).
        sys.stderr.write(f"waiting up to {args.wait:g} s for the daemon {args.head!r} at "
                         f"{args.connect}\n")
        sys.stderr.flush()
    client = client_of(args, wait_s)
    bag = None
    try:
        bag = BagWriter(args.out)
        recording = Recording(client, bag, settings)
        # Subscribed before the daemon is looked for: nothing of a daemon starting is
        # missed, and one that ends at once is noticed.
        recording.start()
        if not client.wait_alive(max(args.timeout, args.wait)):
            recording.stop()
            bag.remove_if_empty()
            return fail("record", f"no daemon {args.head!r} at {args.connect}: nothing to "
                        "record (is headd run running, with this head.name?)")
        done = threading.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: done.set())
        try:
            _wait(recording, done, args.seconds)
        finally:
            recording.stop()
    finally:
        client.close()
    if recording.failed:
        return fail("record", recording.failed)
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
    while not done.is_set() and not recording.ended.is_set():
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


def domain_id(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= 232:
        raise argparse.ArgumentTypeError(f"{text!r}: a ROS domain id is an integer 0-232")
    return value


def namespace(text: str) -> str:
    from headd.config.rosnames import name_problem

    problem = name_problem(text)
    if problem is not None or text == "/":
        raise argparse.ArgumentTypeError(f"{text!r} is no ROS namespace like /headd/kiel: "
                                         f"{problem or 'the root has no topics of headd'}")
    return text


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
    p.add_argument("--domain-id", type=domain_id, default=0,
                   help="the daemon's ros2.domain_id (0-232)")
    p.add_argument("--namespace", type=namespace,
                   help="the daemon's ros2.namespace (default /headd/<head>)")
    client_options(p, 5.0)
    p.set_defaults(func=cmd_record)
