"""Where the commands' pictures go, and that they say so.

Every command that writes a PNG takes ``--out DIR``, by default ``headd-out`` in the
current directory: one place of its own (made when first needed), so that pictures never
land among the user's files, and one name to look in, delete or ignore. Each has a way to
write none (``--no-plot``; the older ``--plot none`` and ``--plot-dir none`` still work),
and each path written is printed: on stdout beside a table, on stderr when stdout is JSON.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

DEFAULT_OUT = "headd-out"


def add_out_option(p: argparse.ArgumentParser, default: str = DEFAULT_OUT) -> None:
    p.add_argument("--out", default=default, metavar="DIR",
                   help="directory for the PNGs, made if missing (default: %(default)s)")


def add_figure_options(p: argparse.ArgumentParser, name: str, what: str) -> None:
    """``--out``, ``--plot FILE`` and ``--no-plot`` of a command writing one figure,
    ``what``, by default ``DIR/name``."""
    add_out_option(p)
    p.add_argument("--plot", metavar="FILE",
                   help=f"write the {what} to FILE instead of DIR/{name}; 'none': as "
                   "--no-plot")
    p.add_argument("--no-plot", action="store_true", help=f"write no {what}")
    p.set_defaults(figure_name=name)


def add_figures_options(p: argparse.ArgumentParser) -> None:
    """``--out``, ``--plot-dir`` (its older name) and ``--no-plot`` of a command writing
    several figures."""
    add_out_option(p)
    p.add_argument("--plot-dir", metavar="DIR", help="the older name of --out; 'none': as "
                   "--no-plot")
    p.add_argument("--no-plot", action="store_true", help="write no PNG")


def figure_file(args: argparse.Namespace) -> Path | None:
    """The file of a command's one figure (see :func:`add_figure_options`), or None."""
    if args.no_plot or args.plot == "none":
        return None
    return Path(args.plot) if args.plot else Path(args.out) / args.figure_name


def figures_directory(args: argparse.Namespace) -> str | None:
    """The directory of a command's figures (see :func:`add_figures_options`), or None."""
    if args.no_plot or args.plot_dir == "none":
        return None
    return args.plot_dir or args.out


def write_figure(args: argparse.Namespace, write: Callable[[Path], Any]
                 ) -> tuple[str | None, str | None]:
    """``write(path)`` the command's one figure, unless it writes none: (the path written,
    None), or (None, why not) — the results are still printed, and the command then
    fails. ``--out``'s directory is made first; a ``--plot`` file's is not."""
    from headd.pictures import ImageWriteError, ensure_directory

    path = figure_file(args)
    if path is None:
        return None, None
    try:
        if not args.plot:
            ensure_directory(args.out)
        return str(write(path)), None
    except ImageWriteError as err:
        return None, str(err)


def say_written(label: str, paths: Sequence[str | Path], json_output: bool) -> None:
    """One line ``LABEL: PATH`` a file written: on stdout, or on stderr when stdout is
    JSON."""
    stream = sys.stderr if json_output else sys.stdout
    for path in paths:
        print(f"{label}: {path}", file=stream)
