"""``headd web``: the live page of a running daemon (:mod:`headd.web`), served on a local
port by a Zenoh client of the daemon."""

from __future__ import annotations

import argparse
import asyncio
import ipaddress
import sys
from typing import Any

from headd.cli.options import add_calibration_option, client_of, client_options, finite
from headd.cli.output import fail
from headd.config import load_config, with_calibration


def _loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


def cmd_web(args: argparse.Namespace) -> int:
    from headd.web.geometry import ImageGeometry
    from headd.web.server import WebSettings, serve

    config = with_calibration(load_config(args.config), args.calibration)
    args.head = args.head or config.head.name
    geometry = ImageGeometry.of(config)
    if args.image_hz <= 0:
        return fail("web", f"--image-hz {args.image_hz:g}: a rate above 0 is needed")
    if not _loopback(args.bind):
        print(f"headd web: warning: serving on {args.bind}, not a loopback address: whoever "
              "reaches it may command the head as this client's Zenoh user", file=sys.stderr)
    client = client_of(args)

    def ready(url: str) -> None:
        print(f"headd web: serving {url} for head {args.head!r} at {args.connect}",
              file=sys.stderr, flush=True)

    try:
        asyncio.run(serve(client, geometry, args.bind, args.port,
                          WebSettings(image_hz=args.image_hz), ready=ready))
    except OSError as err:
        return fail("web", f"cannot serve on {args.bind}:{args.port}: "
                    f"{err.strerror or err}; give another --port or --bind")
    finally:
        client.close()
    return 0


def add_commands(sub: Any) -> None:
    p = sub.add_parser("web", help="a live page of the daemon on a local port: both "
                       "cameras, the vergence, the axes, the depth map, commands, and a "
                       "click on the right image to fixate there",
                       description="Serve a page that shows a running daemon (both camera "
                       "images, the centre disparity, the axes in their limits, the depth "
                       "map) and commands it (home, stop, explore, jogs; a click on the right "
                       "image fixates that point). A Zenoh client of the daemon: it may run "
                       "on another machine, and obeys the bus's access control.")
    p.add_argument("--config", help="the head's config file, for its head model and "
                   "calibration (what a clicked pixel's direction is reckoned with); "
                   "default: the built-in simulator's")
    add_calibration_option(p)
    p.add_argument("--port", type=int, default=8080, help="the page's TCP port (default 8080)")
    p.add_argument("--bind", default="127.0.0.1", help="the address to serve on (default "
                   "127.0.0.1: this machine only)")
    p.add_argument("--image-hz", type=finite, default=10.0, help="at most this many images "
                   "a second per camera to each page (default 10; the daemon publishes "
                   "cameras.publish_hz)")
    client_options(p)
    p.set_defaults(func=cmd_web, head=None)
