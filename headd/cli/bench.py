"""``headd bench serial|bus|loop|soak|flood|stop|vision|calibration|ros2|images|web``:
performance figures as JSON (the benches themselves are :mod:`headd.bench`)."""

from __future__ import annotations

import argparse
import json
from typing import Any

from headd.cli.figures import add_out_option
from headd.cli.options import positive_int, scale_factor, unit_option
from headd.sim.photos import PHOTO_DIRECTORY as OPENCV_SAMPLES  # opencv-doc's samples


def cmd_bench(args: argparse.Namespace) -> int:
    from headd.bench import run_bench
    from headd.cli.output import fail
    from headd.web.browser import BrowserMissing

    try:
        figures = run_bench(args.what, args)
    except BrowserMissing as err:           # bench images --page
        return fail("bench", f"{args.what} --page {err}")
    print(json.dumps(figures, indent=2))
    return 0


def _add_soak(bsub: Any) -> None:
    b = bsub.add_parser("soak", help="the daemon against the misbehaving simulator (err, "
                        "beyond, stale, silent, disconnect, reset in turn) while commands, a "
                        "viewer's commands, oversized payloads and ignored signals arrive: "
                        "recoveries, limits, exceptions, memory")
    b.add_argument("--minutes", type=float, default=10.0)
    b.add_argument("--drop-rate", type=float, default=0.02, help="replies dropped")
    b.add_argument("--corrupt-rate", type=float, default=0.01,
                   help="replies with a corrupted byte")
    b.add_argument("--seed", type=int, default=0)
    unit_option(b)


def _add_flood(bsub: Any) -> None:
    b = bsub.add_parser("flood", help="headd run on the simulator flooded with oversized "
                        "commands from many sessions: its memory over time, and whether it "
                        "still answers")
    b.add_argument("--clients", type=int, default=20, help="attacking Zenoh sessions")
    b.add_argument("--queries", type=int, default=5, help="queries per session and round")
    b.add_argument("--mb", type=float, default=10.0, help="payload of each query [MB]")
    b.add_argument("--rounds", type=int, default=1, help="times the attack is repeated")
    b.add_argument("--timeout", type=float, default=5.0, help="each query's timeout [s]")
    b.add_argument("--settle-seconds", type=float, default=3.0,
                   help="wait between start-up and the baseline")
    b.add_argument("--idle-seconds", type=float, default=30.0,
                   help="idle time after the attack before the last reading")
    unit_option(b)


def _add_web(bsub: Any) -> None:
    b = bsub.add_parser("web", help="headd web on headd run (the simulator) under a command "
                        "flood, idle websockets and half-open requests, in turn and at once: "
                        "its memory, and how long a logged-in page's stop takes meanwhile")
    b.add_argument("--jogs", type=int, default=20000, help="jogs the flooding page sends")
    b.add_argument("--stops", type=int, default=200000, help="stops the other flooding "
                   "page sends")
    b.add_argument("--idle", type=int, default=2000, help="websockets that never read")
    b.add_argument("--half-open", type=int, default=1000, help="requests whose headers "
                   "never end, each opened again when closed")
    b.add_argument("--seconds", type=float, default=15.0, help="each attack's time in place")


def _add_stop(bsub: Any) -> None:
    b = bsub.add_parser("stop", help="a stop while a client floods the daemon (the trc "
                        "driver on the pty simulator) with moves: how long it takes to be "
                        "answered (beside a stop with no flood) and the axes to stop, and "
                        "whether the flood moves them after")
    b.add_argument("--trials", type=positive_int, default=5, help="daemons started, each "
                   "flooded and stopped once")
    b.add_argument("--threads", type=positive_int, default=16, help="the flooding client's "
                   "threads, on one session")


def add_commands(sub: Any) -> None:
    p = sub.add_parser("bench", help="measure performance; prints JSON")
    bsub = p.add_subparsers(dest="what", required=True, metavar="WHAT")
    p.set_defaults(func=cmd_bench)
    b = bsub.add_parser("serial", help="full state reads per second over the simulated line")
    b.add_argument("--seconds", type=float, default=3.0, help="measuring time per baud rate")
    b.add_argument("--baud", type=int, nargs="+", default=[38400, 115200])
    unit_option(b)
    b = bsub.add_parser("bus", help="depth-point and state latency to another process, "
                        "and the state rate sustained")
    b.add_argument("--points", type=int, default=500)
    b.add_argument("--seconds", type=float, default=2.0)
    unit_option(b)
    b = bsub.add_parser("loop", help="vergence loop cycles per second in fixations of the "
                        "simulated lab: on lockstep time, rendering excluded and included; "
                        "in real time, paced by the cameras at 25 and 60 fps, in-process and "
                        "over the simulated TRC line at 38400 and 115200 baud, beside the "
                        "frame rate and the bytes each cycle puts on the line")
    b.add_argument("--cycles", type=positive_int, default=300,
                   help="at least this many cycles, in whole fixations (lockstep)")
    b.add_argument("--paced-cycles", type=positive_int, default=30,
                   help="cycles of each real-time run")
    unit_option(b)
    _add_soak(bsub)
    _add_flood(bsub)
    _add_web(bsub)
    _add_stop(bsub)
    b = bsub.add_parser("vision", help="disparity speed per 512x480 pair, beside OpenCV "
                        "StereoBM and StereoSGBM")
    b.add_argument("--repeats", type=positive_int, default=50,
                   help="timed calls of each method (in each round)")
    b.add_argument("--rounds", type=positive_int, default=5,
                   help="rounds of the dense map and StereoBM, their calls taken in turn")
    b.add_argument("--disparity", type=float, default=12.3, help="of the test pair [px]")
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--real", nargs="?", const=str(OPENCV_SAMPLES), metavar="DIR",
                   help="instead: fixated crops of the real pairs with ground truth in DIR "
                   "(<name>L.*, <name>R.*, <name>GT.png; Middlebury 2014/2021 scenes, "
                   "im0.png, im1.png, disp0.pfm, calib.txt, in DIR or its subdirectories; "
                   "chessboard calibration pairs "
                   "left<name>.*, right<name>.*, 9x6; default: opencv-doc's Aloe pair and "
                   "stereo calibration set in %(const)s), per pair beside StereoBM and "
                   "StereoSGBM, the error against coverage (JSON and a PNG per pair) and "
                   "photometric variants")
    b.add_argument("--scale", type=scale_factor, default=1.0,
                   help="--real: the Middlebury pairs at this factor of their size (images "
                   "by area, the truth with them; 0.25 for a 2014 scene at quarter size); "
                   "the calibration pairs at their own")
    b.add_argument("--fixations", type=positive_int, default=24,
                   help="--real: fixated crops per pair in the set scored")
    b.add_argument("--split", choices=("tune", "report"), default="report",
                   help="--real: the set of fixations: each pair's even-numbered (tune) or "
                   "odd-numbered (report); see docs/vision.md")
    b.add_argument("--replay", metavar="BAG", help="instead: the pairs a daemon converged on, "
                   "from a recording (headd record --images): the dense map beside StereoBM "
                   "on them, and the loop's residual at the centre")
    add_out_option(b)
    b.add_argument("--no-plot", action="store_true", help="--real: write no PNG")
    b = bsub.add_parser("ros2", help="the vergence loop's rate in real time at 25 fps with "
                        "the ROS 2 images published (JPEG, to a subscriber in another "
                        "process) beside its rate without, in rounds")
    b.add_argument("--rounds", type=positive_int, default=3, help="pairs of runs")
    b.add_argument("--cycles", type=positive_int, default=150, help="cycles of each run")
    b.add_argument("--image-rate", type=float, default=25.0, help="images per camera [Hz]")
    unit_option(b)
    b = bsub.add_parser("images", help="the vergence loop's rate in real time at 25 fps with "
                        "headd's camera images published (JPEG on headd/<head>/camera/<side>, "
                        "to a subscriber in another process that decodes them) beside its "
                        "rate without, in rounds")
    b.add_argument("--rounds", type=positive_int, default=3, help="pairs of runs")
    b.add_argument("--cycles", type=positive_int, default=150, help="cycles of each run")
    b.add_argument("--rate", type=float, default=5.0, help="images per camera [Hz]")
    b.add_argument("--page", action="store_true", help="also headd web on them, its page "
                   "open in a headless chromium (needs chromium, chromium-driver, selenium)")
    unit_option(b)
    b = bsub.add_parser("calibration", help="calibrated cameras: the remap of a pair to the "
                        "nominal pinhole camera, beside the plain grab and undistorting only "
                        "a patch or a point")
    b.add_argument("--repeats", type=positive_int, default=100)
    unit_option(b)
