"""``headd web``: the live page of a running daemon (:mod:`headd.web`), served on a local
port by a Zenoh client of the daemon."""

from __future__ import annotations

import argparse
import asyncio
import ipaddress
import resource
import secrets
import sys
from typing import Any

from headd.cli.options import add_calibration_option, client_of, client_options, finite
from headd.cli.output import fail
from headd.config import ConfigError, load_config, read_secret, with_calibration

MIN_TOKEN_CHARS = 16


def _loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


def tcp_port(text: str) -> int:
    """A TCP port for --port: 0 (any free one) to 65535."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"{value}: a TCP port is 0-65535 (0: any free one)")
    return value


def host_name(text: str) -> str:
    from headd.web.access import host_name_error

    error = host_name_error(text)
    if error is not None:
        raise argparse.ArgumentTypeError(error)
    return text


def _token(path: str | None) -> str:
    """The login token: the operator's, from ``path``, or a new one."""
    if path is None:
        return secrets.token_urlsafe(24)
    token = read_secret(path, "--token-file")
    if len(token) < MIN_TOKEN_CHARS or not token.isprintable() or " " in token:
        raise ConfigError(f"--token-file {path}: the token on its first line must be at "
                          f"least {MIN_TOKEN_CHARS} printable characters without spaces")
    return token


def _enough_files() -> None:
    """The soft limit on open files raised to the hard one: the server takes up to its
    MAX_CONNECTIONS at once, beyond the 1024 many systems start with."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if hard == resource.RLIM_INFINITY or soft < hard:
        try:
            resource.setrlimit(resource.RLIMIT_NOFILE, (hard, hard))
        except (ValueError, OSError):
            pass                 # what there is: beyond it, a connection is refused


def cmd_web(args: argparse.Namespace) -> int:
    from headd.web.geometry import ImageGeometry
    from headd.web.server import WebSettings, serve, url_of

    config = with_calibration(load_config(args.config), args.calibration)
    args.head = args.head or config.head.name
    geometry = ImageGeometry.of(config)
    if args.image_hz <= 0:
        return fail("web", f"--image-hz {args.image_hz:g}: a rate above 0 is needed")
    token = _token(args.token_file)
    if not _loopback(args.bind):
        print(f"headd web: warning: serving on {args.bind}, not a loopback address: whoever "
              "reaches it may watch the head and stop it (commands need the login)",
              file=sys.stderr)
    client = client_of(args)
    _enough_files()

    def ready(url: str, port: int) -> None:
        shown = url if args.bind not in ("0.0.0.0", "::", "") else url_of("127.0.0.1", port)
        login = (f"{shown}?token={token}" if args.token_file is None
                 else f"{shown}?token=<the token in {args.token_file}>")
        print(f"headd web: serving {shown} for head {args.head!r} at {args.connect}; to "
              f"command, log in at {login}", file=sys.stderr, flush=True)

    try:
        asyncio.run(serve(client, geometry, args.bind, args.port,
                          WebSettings(image_hz=args.image_hz), token=token,
                          allowed_hosts=tuple(args.allow_host), ready=ready))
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
    p.add_argument("--port", type=tcp_port, default=8080, help="the page's TCP port "
                   "(default 8080; 0: any free one, printed at start)")
    p.add_argument("--bind", default="127.0.0.1", help="the address to serve on (default "
                   "127.0.0.1: this machine only)")
    p.add_argument("--allow-host", action="append", default=[], type=host_name,
                   metavar="NAME", help="a host name the page may be opened by, beside the "
                   "bound address and localhost (repeatable); any other Host is refused "
                   "(403): a site whose name was made to resolve here cannot use the page")
    p.add_argument("--token-file", metavar="FILE", help="the login token on its first line "
                   "(at least 16 characters); default: a new token each start, printed "
                   "in the address to open (a page without it watches, and may stop)")
    p.add_argument("--image-hz", type=finite, default=30.0, help="at most this many images "
                   "a second per camera to each page (default 30; each page asks for its "
                   "own rate up to it, and gets at most the camera's frame rate, "
                   "cameras.fps, whatever cameras.publish_hz is)")
    client_options(p)
    p.set_defaults(func=cmd_web, head=None)
