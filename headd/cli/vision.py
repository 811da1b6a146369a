"""``headd vision``: PNGs of what the disparity measurement sees, level by level."""

from __future__ import annotations

import argparse
import json
from typing import Any

from headd.cli.figures import DEFAULT_OUT, add_out_option, say_written
from headd.config import ConfigError

# Its own folder: the level pictures' names (level0_phase.png, overview.png) do not say
# which command made them.
VISION_OUT = f"{DEFAULT_OUT}/vision"


def _pair(args: argparse.Namespace) -> tuple[Any, Any]:
    """The grey image pair: read from LEFT and RIGHT, or the synthetic one."""
    import cv2

    from headd.vision.synthetic import shifted_pair, to_uint8

    if args.synthetic is not None:
        if args.left or args.right:
            raise ConfigError("give either LEFT RIGHT images or --synthetic, not both")
        left, right = (to_uint8(x) for x in shifted_pair(args.synthetic))
        return left, right
    if not (args.left and args.right):
        raise ConfigError("give LEFT and RIGHT images (or --synthetic DISPARITY)")
    images = []
    for path in (args.left, args.right):
        image = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise ConfigError(f"cannot read image {path!r}")
        images.append(image)
    return images[0], images[1]


def cmd_vision(args: argparse.Namespace) -> int:
    from headd.vision.figures import write_level_figures

    left, right = _pair(args)
    try:
        written = write_level_figures(left, right, args.out, levels=args.levels)
    except ValueError as err:
        raise ConfigError(str(err)) from err
    print(json.dumps({"out": args.out, "files": [p.name for p in written]}))
    say_written("figure", written, json_output=True)
    return 0


def add_commands(sub: Any) -> None:
    p = sub.add_parser("vision", help="write PNGs of what the disparity measurement sees, "
                       "level by level")
    p.add_argument("left", nargs="?", help="left image (any format OpenCV reads; grey)")
    p.add_argument("right", nargs="?", help="right image")
    add_out_option(p, VISION_OUT)
    p.add_argument("--levels", type=int, help="pyramid levels (default: down to ~16x15)")
    p.add_argument("--synthetic", type=float, metavar="DISPARITY",
                   help="instead of images, a textured plane at this disparity [px]")
    p.set_defaults(func=cmd_vision)
