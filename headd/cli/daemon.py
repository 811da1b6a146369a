"""``headd run``, the daemon; and its clients ``status``, ``stop``, ``home``, ``fixate`` and
``move``, which print the reply in words or (``--json``) as JSON (``explore`` is in
:mod:`headd.cli.explore`, ``watch`` in :mod:`headd.cli.watch`)."""

from __future__ import annotations

import argparse
import json
import logging
import re
import threading
from typing import Any

from headd.cli.explore import depth_summary, depth_table
from headd.cli.options import (
    add_calibration_option,
    client_of,
    client_options,
    finite,
    json_option,
    unit_option,
    with_unit,
)
from headd.cli.output import EXIT_FAILURE, fail
from headd.cli.owned import call_stopping_on_end
from headd.config import ConfigError, load_config, with_calibration, with_endpoints

log = logging.getLogger(__name__)

RUN_EPILOG = ("Signals: SIGTERM, SIGINT, SIGHUP, SIGQUIT, SIGXCPU and SIGPWR stop the axes and "
              "shut down cleanly (exit 0); SIGUSR1, SIGUSR2, SIGALRM, SIGVTALRM, SIGPROF, SIGIO, "
              "SIGSTKFLT, SIGXFSZ, the real-time signals and the terminal's stops (SIGTSTP, "
              "SIGTTIN, SIGTTOU) are logged and ignored; SIGPIPE is ignored (a write to a "
              "closed pipe fails instead).")


def cmd_run(args: argparse.Namespace) -> int:
    import faulthandler

    from headd.backends import check_assembly
    from headd.calibration.camera import uncalibrated_note
    from headd.daemon import Daemon, signals
    from headd.systemd import Notifier

    config = with_endpoints(with_unit(load_config(args.config), args.unit), listen=args.listen,
                            connect=args.connect)
    config = with_calibration(config, args.calibration)
    check_assembly(config)          # a bad name or calibration file: refused before anything moves
    if config.motion.backend == "replay":
        raise ConfigError("motion.backend = \"replay\" runs under headd explore (--config "
                          "or --replay BAG), not the daemon: a replay keeps the recording's "
                          "time, which the daemon's threads (on the wall or the fast clock) "
                          "cannot")
    note = uncalibrated_note(config)
    # If systemd's watchdog has to abort a hung daemon, the journal shows where each
    # thread was.
    faulthandler.enable()
    daemon = Daemon(config, once=args.once, notifier=Notifier.from_environment())
    ignore_signals = signals.install(daemon.shutdown)

    def announce() -> None:
        if daemon.ready.wait(timeout=120):
            log.info("head %r serving on %s", config.head.name,
                     ", ".join(config.zenoh.listen) or "its connections")
            if note is not None:
                log.info("%s", note)
    threading.Thread(target=announce, daemon=True).start()
    code = daemon.run()
    ignore_signals()             # stopped: a late signal must not end the exit by a signal
    if code:
        return fail("run", where_to_change(daemon.error or "failed", args))
    if args.once:
        result = daemon.last_result
        if result is None:
            return fail("run", "the exploration did not run")
        print(depth_table([p.to_json() for p in result.points], depth_summary(result)))
        return 0 if result.points else EXIT_FAILURE
    return 0


# The daemon names the keys of the configuration to change; only the command line knows
# whether the endpoints came from it.
_CHANGE_KEY = re.compile(r"; change zenoh\.(listen|connect) in (.+)$")
_CHECK_KEYS = re.compile(r"; check zenoh\.listen and zenoh\.connect in (.+)$")


def where_to_change(error: str, args: argparse.Namespace) -> str:
    """The daemon's one-line ``error`` with advice that names the option as well as the
    key: ``--listen`` or ``--connect`` if they gave the endpoints, else beside the key."""
    found = _CHANGE_KEY.search(error)
    if found is not None:
        key, source = found.groups()
        if getattr(args, key):
            advice = f"change --{key} ENDPOINT (it stands in for zenoh.{key})"
        elif args.config is None:
            advice = (f"give another with --{key} ENDPOINT, or set zenoh.{key} in a config "
                      "file (--config FILE)")
        else:
            advice = f"change zenoh.{key} in {source}, or give another with --{key} ENDPOINT"
        return f"{error[:found.start()]}; {advice}"
    found = _CHECK_KEYS.search(error)
    if found is not None:
        where = "a config file (--config FILE)" if args.config is None else found.group(1)
        return (f"{error[:found.start()]}; check --listen and --connect, or zenoh.listen and "
                f"zenoh.connect in {where}")
    return error


def axis_target(text: str) -> tuple[str, float]:
    """``pan=10`` -> ("pan", 10.0)."""
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"{text!r}: expected AXIS=DEGREES, e.g. pan=10")
    return name, finite(value)


# Interrupted or given up waiting, these stop what they started (headd.cli.owned).
STARTS_MOTION = ("home", "fixate", "move")


def cmd_call(args: argparse.Namespace) -> int:
    """status, stop, home, fixate, move: one command; the reply in words (headd.bus.replies),
    or with ``--json`` as the daemon sent it."""
    payload: dict | None = None
    if args.command == "fixate":
        payload = {"azimuth_deg": args.azimuth_deg, "elevation_deg": args.elevation_deg}
    elif args.command == "move":
        payload = {"axes": dict(args.targets), "relative": args.relative,
                   "wait": not args.no_wait}
        if args.speed is not None:
            payload["speed"] = args.speed
    client = client_of(args)
    try:
        if args.command in STARTS_MOTION and not getattr(args, "no_wait", False):
            reply = call_stopping_on_end(client, args.command, payload, args.timeout)
        else:
            reply = client.call(args.command, payload, timeout_s=args.timeout)
    finally:
        client.close()
    if args.json:
        print(json.dumps(reply, indent=2))
    else:
        print("\n".join(reply_lines(args, reply)))
    return 0


def reply_lines(args: argparse.Namespace, reply: dict[str, Any]) -> list[str]:
    """The reply to ``args.command`` in words."""
    from headd.bus.replies import fixation_lines, move_lines, status_lines, summary

    if args.command == "status":
        return status_lines(reply)
    if args.command == "fixate":
        return fixation_lines(reply, (args.azimuth_deg, args.elevation_deg))
    if args.command == "move":
        return move_lines(reply, dict(args.targets), args.relative)
    return [summary(args.command, reply)]


def add_commands(sub: Any) -> None:
    p = sub.add_parser("run", help="the daemon: drive the head, explore, serve Zenoh",
                       description="The daemon: open the bus, the motion controller and the "
                       "cameras, home the head, explore, and serve commands over Zenoh.",
                       epilog=RUN_EPILOG)
    p.add_argument("--config", help="config file (default: the built-in simulator)")
    p.add_argument("--once", action="store_true",
                   help="explore once, print the depth table and exit")
    add_calibration_option(p)
    unit_option(p, default=None)
    p.add_argument("--listen", action="append", metavar="ENDPOINT",
                   help="listen on this Zenoh endpoint instead of zenoh.listen (repeatable; "
                   "checked as zenoh.listen is)")
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help="connect to this Zenoh router or peer instead of zenoh.connect "
                   "(repeatable; checked as zenoh.connect is, so not with zenoh.users_file)")
    p.set_defaults(func=cmd_run)

    for name, text in (("status", "the daemon's state: the mode, each axis, the cameras, the "
                        "calibration"), ("stop", "stop all motion"), ("home", "home all axes")):
        p = sub.add_parser(name, help=text)
        client_options(p, 60.0 if name == "home" else 10.0)
        json_option(p)
        p.set_defaults(func=cmd_call)
    p = sub.add_parser("fixate", help="fixate a direction and print the depth measured")
    p.add_argument("azimuth_deg", type=finite)
    p.add_argument("elevation_deg", type=finite)
    client_options(p, 30.0)
    json_option(p)
    p.set_defaults(func=cmd_call)
    p = sub.add_parser("move", help="move axes to angles (or by offsets), within their soft "
                       "limits; the reply when they are there")
    p.add_argument("targets", nargs="+", type=axis_target, metavar="AXIS=DEG",
                   help="e.g. pan=10 tilt=-5")
    p.add_argument("--relative", action="store_true", help="offsets from where the axes "
                   "were last sent (where they are, after a stop)")
    p.add_argument("--speed", type=finite, help="a fraction (0-1] of each axis's speed")
    p.add_argument("--no-wait", action="store_true", help="reply at once, not at the end")
    client_options(p, 60.0)
    json_option(p)
    p.set_defaults(func=cmd_call)
