"""The ``headd`` command line."""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
from collections.abc import Callable, Sequence

from drivers.errors import HeadError
from headd import __version__
from headd.config import ConfigError, load_config, to_toml

EXIT_FAILURE = 1
EXIT_CONFIG = 2


def _fail(command: str, message: str, code: int = EXIT_FAILURE) -> int:
    print(f"headd {command}: {message}", file=sys.stderr)
    return code


def cmd_probe(args: argparse.Namespace) -> int:
    from headd.hardware import make_motion

    config = load_config(args.config)
    motion = make_motion(config)
    try:
        info = motion.open()
        states = motion.read_state()
    finally:
        motion.close()
    print(json.dumps({"controller": info.to_json(),
                      "axes": {name: s.to_json() for name, s in states.items()}}, indent=2))
    return 0


def cmd_sim(args: argparse.Namespace) -> int:
    from drivers.clock import WALL_CLOCK
    from sim.mechanics import SimHead
    from sim.pmac_server import PmacServer

    config = load_config(args.config)
    head = SimHead(config.model, WALL_CLOCK)
    server = PmacServer(head, baudrate=args.baudrate or config.motion.baudrate,
                        emulate_line=not args.no_line_emulation, link_path=args.link)
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    server.start()
    try:
        print(json.dumps({"serial": server.path, "link": args.link, "baudrate": server.baudrate,
                          "motors": {str(a.motor): a.name for a in config.model.axes.values()},
                          "head_model": config.model.name}), flush=True)
        done.wait()
    finally:
        server.stop()
    return 0


def cmd_config_check(args: argparse.Namespace) -> int:
    config = load_config(args.file)
    print(f"{args.file}: ok (head {config.head.name!r}, model {config.head.model}, "
          f"motion backend {config.motion.backend})")
    return 0


def cmd_config_show(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    print(f"# effective configuration from {config.source}")
    print(to_toml(config.to_dict()), end="")
    return 0


def cmd_vision(args: argparse.Namespace) -> int:
    import cv2

    from headd.vision.figures import write_figures
    from headd.vision.synthetic import shifted_pair, to_uint8

    if args.synthetic is not None:
        if args.left or args.right:
            raise ConfigError("give either LEFT RIGHT images or --synthetic, not both")
        left, right = (to_uint8(x) for x in shifted_pair(args.synthetic))
    else:
        if not (args.left and args.right):
            raise ConfigError("give LEFT and RIGHT images (or --synthetic DISPARITY)")
        images = []
        for path in (args.left, args.right):
            image = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
            if image is None:
                raise ConfigError(f"cannot read image {path!r}")
            images.append(image)
        left, right = images
    try:
        written = write_figures(left, right, args.out, levels=args.levels)
    except ValueError as err:
        raise ConfigError(str(err)) from err
    print(json.dumps({"out": args.out, "files": [p.name for p in written]}))
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from headd import bench

    result = bench.BENCHES[args.what](args)
    print(json.dumps(result, indent=2))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="headd", description="Driver and controller daemon "
                                     "for an active stereo head (TRC BiSight/UniSight).")
    parser.add_argument("--version", action="version", version=f"headd {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("probe", help="open the motion controller, print its identification "
                       "and the state of all axes as JSON")
    p.add_argument("--config", help="config file (default: the built-in simulator)")
    p.set_defaults(func=cmd_probe)

    p = sub.add_parser("sim", help="serve the simulated controller on a pseudo-terminal")
    p.add_argument("--config", help="config file whose head model is simulated")
    p.add_argument("--baudrate", type=int, help="emulated line speed (default: the config's)")
    p.add_argument("--link", help="also make this path a symlink to the pty (stable across "
                   "simulated reconnects)")
    p.add_argument("--no-line-emulation", action="store_true",
                   help="answer at once instead of at the line's speed")
    p.set_defaults(func=cmd_sim)

    p = sub.add_parser("config", help="check or show a configuration")
    csub = p.add_subparsers(dest="config_command", required=True, metavar="ACTION")
    c = csub.add_parser("check", help="validate a config file")
    c.add_argument("file")
    c.set_defaults(func=cmd_config_check)
    c = csub.add_parser("show", help="print the effective configuration as TOML")
    c.add_argument("--config", help="config file (default: the built-in default)")
    c.set_defaults(func=cmd_config_show)

    p = sub.add_parser("vision", help="write PNGs of what the disparity measurement sees, "
                       "level by level")
    p.add_argument("left", nargs="?", help="left image (any format OpenCV reads; grey)")
    p.add_argument("right", nargs="?", help="right image")
    p.add_argument("--out", required=True, help="directory for the PNGs")
    p.add_argument("--levels", type=int, help="pyramid levels (default: down to ~16x15)")
    p.add_argument("--synthetic", type=float, metavar="DISPARITY",
                   help="instead of images, a textured plane at this disparity [px]")
    p.set_defaults(func=cmd_vision)

    p = sub.add_parser("bench", help="measure performance; prints JSON")
    bsub = p.add_subparsers(dest="what", required=True, metavar="WHAT")
    b = bsub.add_parser("serial", help="full state reads per second over the simulated line")
    b.add_argument("--seconds", type=float, default=3.0, help="measuring time per baud rate")
    b.add_argument("--baud", type=int, nargs="+", default=[38400, 115200])
    b.set_defaults(func=cmd_bench)
    b = bsub.add_parser("vision", help="disparity speed per 512x480 pair, beside OpenCV "
                        "StereoBM and StereoSGBM")
    b.add_argument("--repeats", type=int, default=50)
    b.add_argument("--disparity", type=float, default=12.3, help="of the test pair [px]")
    b.add_argument("--seed", type=int, default=0)
    b.set_defaults(func=cmd_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    name = args.command if args.command != "config" else f"config {args.config_command}"
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except ConfigError as err:
        return _fail(name, str(err), EXIT_CONFIG)
    except HeadError as err:
        return _fail(name, str(err))
    except KeyboardInterrupt:
        return 130
