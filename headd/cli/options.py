"""Options more than one command takes, and the types of values argparse checks."""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Sequence
from typing import Any

from headd.config import (
    Config,
    ConfigError,
    HeadSection,
    SimSection,
    ZenohSection,
    settings_of,
)


def degree_range(text: str) -> tuple[float, float]:
    """'A:B' (degrees) for --azimuth and --elevation."""
    try:
        a, b = (float(x) for x in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a range A:B in degrees") from None
    if not (math.isfinite(a) and math.isfinite(b)) or a > b:
        raise argparse.ArgumentTypeError(f"{text!r}: need finite A <= B")
    return a, b


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} is not positive")
    return value


def finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def positive_float(text: str) -> float:
    """A finite number more than 0."""
    value = finite(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{value:g} is not positive")
    return value


def scale_factor(text: str) -> float:
    """A factor of an image's size for --scale: more than 0, at most 1."""
    value = finite(text)
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f"{value:g} is not in (0, 1]")
    return value


def unit_number(text: str) -> int:
    """A simulated unit's number for --unit, within [sim] unit's range."""
    s = settings_of(SimSection)["unit"]
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if not s.low <= value <= s.high:
        raise argparse.ArgumentTypeError(f"{value}: allowed is {s.low:.0f}-{s.high:.0f} (0: the "
                                         "ideal head)")
    return value


def unit_option(p: argparse.ArgumentParser, default: int | None = 0) -> None:
    """``--unit N``: which simulated unit the command builds (docs/simulator.md);
    ``default`` None: the config's [sim] unit."""
    where = "the config's sim.unit" if default is None else str(default)
    p.add_argument("--unit", type=unit_number, default=default, metavar="N",
                   help="the simulated unit: 0 the ideal head, N >= 1 a unit drawn from seed N "
                   f"with its own lens distortion, intrinsics, mounting, encoder zeros, "
                   f"photometry, noise and frame latency (default: {where})")


def textures_option(p: argparse.ArgumentParser) -> None:
    """``--textures SET``: how the in-process simulator's scenes are textured ([sim]
    textures)."""
    from headd.backends import assembly_names

    textures = settings_of(SimSection)["textures"]
    p.add_argument("--textures", choices=assembly_names()["sim.textures"],
                   default=textures.default,
                   help="the simulated scenes' textures: procedural, or crops of the real "
                   f"photographs of opencv-doc (default: {textures.default})")


def with_unit(config: Any, unit: int | None) -> Any:
    """``config`` with its [sim] unit replaced by ``--unit``, if given."""
    from dataclasses import replace

    return config if unit is None else replace(config, sim=replace(config.sim, unit=unit))


_RANGE = re.compile(r"^-?\d+(\.\d*)?:-?\d+(\.\d*)?$")


def join_ranges(argv: Sequence[str]) -> list[str]:
    """``--azimuth -55:50`` as ``--azimuth=-55:50``: argparse would take the leading minus
    for an option."""
    out: list[str] = []
    for arg in argv:
        if out and out[-1] in ("--azimuth", "--elevation") and _RANGE.match(arg):
            out[-1] = f"{out[-1]}={arg}"
        else:
            out.append(arg)
    return out


def client_options(p: argparse.ArgumentParser, timeout: float = 10.0, *,
                   from_config: bool = False) -> None:
    """What a client of the daemon needs: where it is, which head, how long to wait, and
    the login. ``from_config``: also ``--config FILE``, the daemon's config, which gives
    where it listens and the head's name (``--connect`` and ``--head`` stand in for them)."""
    if from_config:
        p.add_argument("--config", dest="client_config", metavar="FILE",
                       help="the daemon's config file: the head's name (head.name) and where "
                       "the daemon listens (its first zenoh.listen endpoint, an unspecified "
                       "address as this host's loopback; else its first zenoh.connect "
                       "router), and its daemon.state_rate_hz")
    p.add_argument("--connect", default=None if from_config else ZenohSection().listen[0],
                   metavar="ENDPOINT", help="the daemon's (or a router's) Zenoh endpoint"
                   + (" (default: from --config, or the built-in default's)" if from_config
                      else ""))
    p.add_argument("--head", default=None if from_config else HeadSection().name,
                   help="the head's name (head.name)")
    p.add_argument("--timeout", type=float, default=timeout, help="reply timeout [s]")
    p.add_argument("--user", help="log in to Zenoh as this user (zenoh.users_file)")
    p.add_argument("--password-file", metavar="FILE", help="the user's password")


_UNSPECIFIED = {"0.0.0.0": "127.0.0.1", "[::]": "[::1]"}


def daemon_endpoint(config: Config) -> str:
    """Where a client reaches the daemon of ``config``: its first zenoh.listen endpoint
    (an unspecified address, which a client cannot connect to, as the loopback), else
    the first router it connects to."""
    z = config.zenoh
    if z.listen:
        proto, _, address = z.listen[0].partition("/")
        host, sep, rest = address.rpartition(":")
        return f"{proto}/{_UNSPECIFIED.get(host, host)}{sep}{rest}" if sep else z.listen[0]
    if z.connect:
        return z.connect[0]
    raise ConfigError(f"{config.source} gives no zenoh.listen or zenoh.connect endpoint to "
                      "reach the daemon at; give --connect ENDPOINT")


def client_of(args: argparse.Namespace, wait_s: float = 2.0,
              config: Config | None = None) -> Any:
    """A client of the daemon, from :func:`client_options`; what ``--connect`` and
    ``--head`` leave out, from ``config`` (the daemon's)."""
    from headd.bus import Client
    from headd.config import read_secret

    password = ""
    if args.password_file:
        if not args.user:
            raise ConfigError("--password-file needs --user")
        password = read_secret(args.password_file, "--password-file")
    elif args.user:
        raise ConfigError("--user needs --password-file (a password on the command line "
                          "would show in ps)")
    connect, head = args.connect, args.head
    if config is not None:
        connect = connect or daemon_endpoint(config)
        head = head or config.head.name
    return Client(head, connect, user=args.user or "", password=password, wait_s=wait_s)


def json_option(p: argparse.ArgumentParser) -> None:
    """``--json``: the machine's output (a client command's reply as the daemon sent it)
    instead of a person's."""
    p.add_argument("--json", action="store_true", help="print the daemon's reply as JSON "
                   "(docs/messages.md), not in words")


def add_calibration_option(p: argparse.ArgumentParser) -> None:
    """``--calibration FILE``: the cameras' calibration, standing in for calibration.file."""
    p.add_argument("--calibration", metavar="FILE", help="the cameras' calibration file "
                   "(headd calibrate cameras --out), instead of calibration.file; it must be "
                   "of this head, head model and image size; its [head_calibration] "
                   "(headd calibrate head), if any, is applied too")
