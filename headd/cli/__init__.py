"""The ``headd`` command line: the parser, assembled from each group's commands, and
:func:`main`, which runs one and turns every expected failure into one line on stderr.

The groups: :mod:`headd.cli.daemon` (``run`` and its clients), :mod:`headd.cli.watch`,
:mod:`headd.cli.explore`, :mod:`headd.cli.sim` (``sim``, ``probe``), :mod:`headd.cli.console`,
:mod:`headd.cli.config`,
:mod:`headd.cli.calibrate`, :mod:`headd.cli.vision`, :mod:`headd.cli.jog`,
:mod:`headd.cli.record`, :mod:`headd.cli.web`, :mod:`headd.cli.experiments` and
:mod:`headd.cli.bench`; what a
failure and an unwritable output look like is :mod:`headd.cli.output`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from headd import __version__, journal
from headd.cli import (
    bench,
    calibrate,
    config,
    console,
    daemon,
    experiments,
    explore,
    jog,
    record,
    sim,
    vision,
    watch,
    web,
)
from headd.cli.options import join_ranges
from headd.cli.output import EXIT_CONFIG, OutputError, fail, guard_stdout, output_failed
from headd.cli.signals import Interrupted
from headd.config import ConfigError
from headd.drivers.errors import HeadError

# In the order `headd --help` lists them.
GROUPS = (sim, console, config, calibrate, vision, daemon, watch, jog, record, web, explore,
          experiments, bench)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="headd", description="Driver and controller daemon "
                                     "for an active stereo head (TRC BiSight/UniSight).")
    parser.add_argument("--version", action="version", version=f"headd {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for group in GROUPS:
        group.add_commands(sub)
    return parser


def _command_name(args: argparse.Namespace) -> str:
    """The command as messages name it: ``config show``, ``experiment linear-unit``."""
    if args.command == "config":
        return f"config {args.config_command}"
    if args.command == "calibrate":
        return f"calibrate {args.calibrate_command}"
    if args.command == "experiment":
        return f"experiment {args.experiment}"
    return args.command


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(join_ranges(sys.argv[1:] if argv is None else argv))
    journal.configure(daemon=args.command == "run", verbose=args.verbose)
    name = _command_name(args)
    func: Callable[[argparse.Namespace], int] = args.func
    guard_stdout()
    try:
        code = func(args)
        if sys.stdout is not None:
            sys.stdout.flush()       # a full disk or a gone reader shows now, not at exit
        return code
    except OutputError as err:       # e.g. `headd watch | head`: the reader has gone
        return output_failed(name, err)
    except ConfigError as err:
        return fail(name, str(err), EXIT_CONFIG)
    except HeadError as err:
        return fail(name, str(err))
    except Interrupted as end:       # the command stopped what it moved, and said so
        print(f"headd {name}: {end}", file=sys.stderr)
        return end.exit_code
    except KeyboardInterrupt:
        return 130
    except Exception as err:
        from headd.bus import BusError
        from headd.bus.messages import CommandError
        from headd.pictures import ImageWriteError
        if isinstance(err, (BusError, CommandError, ImageWriteError)):
            text = str(err).splitlines()[0]
            return fail(name, text.removeprefix(f"{name}: "))
        raise
