"""``headd calibrate cameras``: each camera's intrinsics and distortion and the pair's
extrinsics, from views of a chessboard: saved pairs (``--images``), the built-in
simulator (``--unit``) or the live cameras of a config; the summary as JSON, the file
(``--out``) and ROS camera_info (``--camera-info``)."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from datetime import UTC, datetime
from typing import Any

from headd.cli.calibration_report import (
    Progress,
    camera_identity,
    cameras_text,
    check_text,
    every_nth,
    head_text,
    report,
)
from headd.cli.options import positive_int, unit_number
from headd.cli.signals import stopping_on_signals
from headd.config import Config, load_config
from headd.drivers.model import AXIS_NAMES, SIDES

DEFAULT_PATTERN = "9x6"
DEFAULT_SQUARE_MM = 25.0
BOARD_DISTANCE_MM = 1000.0       # headd.calibration.headfit.BOARD_DISTANCE_MM


progress = Progress()           # stderr; stdout is the summary


def require_whole_head(config: Config, what: str) -> None:
    """Refuse a calibration of a head that lacks what it calibrates: the camera
    calibration is of a pair, the head's of all four axes (``what``: "pair" or "axes")."""
    from headd.calibration.errors import CalibrationError

    model = config.model
    if what == "pair" and model.camera_sides != SIDES:
        raise CalibrationError(f"a {model.shape} head has one camera, and the "
                               "camera calibration is of a pair (head.shape)")
    missing = model.missing(*AXIS_NAMES) if what == "axes" else []
    if missing:
        raise CalibrationError(f"a {model.shape} head has no {', '.join(missing)}, "
                               "and the head's calibration fits the zeros of all four axes "
                               "and the pan and tilt geometry (head.shape)")


def cmd_calibrate_cameras(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from headd.calibration.board import Board, parse_pattern
    from headd.calibration.coverage import Coverage, png_beside
    from headd.calibration.errors import CalibrationError
    from headd.calibration.file import write_calibration
    from headd.calibration.rosinfo import write_camera_info
    from headd.calibration.solve import calibrate
    from headd.calibration.verdict import camera_verdict

    if not (args.square_mm > 0):
        raise CalibrationError(f"--square-mm {args.square_mm:g}: the squares' side must be "
                               "positive")
    board = Board(*parse_pattern(args.pattern), args.square_mm)
    config = load_config(args.config)
    require_whole_head(config, "pair")
    views, size = camera_views(args, config, board)
    cal = calibrate(views, board, size)
    cal = replace(cal, head=config.head.name, model=config.model.name,
                  cameras="" if args.images else camera_identity(config, args.unit),
                  date=datetime.now(UTC).isoformat(timespec="seconds"))
    coverage = Coverage.of(views, size)
    summary: dict[str, Any] = {**cal.summary(), "coverage": coverage.to_json(),
                               "cameras": cal.cameras or None}
    if args.out:
        write_calibration(args.out, cal)
        summary["out"] = args.out
        summary["coverage_png"] = str(coverage.write_png(png_beside(args.out)))
    if args.camera_info:
        summary["camera_info"] = [str(p) for p in write_camera_info(args.camera_info, cal)]
    report(summary, cameras_text(summary), camera_verdict(cal, coverage), args.json, progress)
    return 0


def camera_views(args: argparse.Namespace, config: Config, board: Any) -> Any:
    """The views of ``--images``, ``--unit`` or the config's live cameras, and their image
    size, the coverage told as they come in (a line a view with ``-v``)."""
    from headd.assembly import assemble
    from headd.calibration.coverage import CoverageWatch
    from headd.calibration.images import from_directory, pairs_in
    from headd.calibration.live import from_head
    from headd.calibration.simulated import from_simulator, pose_count

    if args.images is None and args.unit is None:
        return from_head(assemble(config, calibrated=False), board, progress,
                         views=args.views, seconds=args.seconds)
    total = (len(pairs_in(args.images)) if args.images is not None
             else pose_count(board, config.model))
    # A terminal's status line is rewritten at each view; a log gets about ten lines.
    watch = CoverageWatch(progress, progress.status, verbose=args.verbose,
                          every=1 if progress.tty else -(-total // 10))
    if args.images is not None:
        views, size = from_directory(args.images, board, progress, watch)
    else:
        views, size = from_simulator(args.unit, board, config.model, progress, watch)
    watch.finish()
    return views, size


def cmd_calibrate_head(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from headd.calibration.camera import load_calibration
    from headd.calibration.errors import CalibrationError
    from headd.calibration.file import check_cameras, write_calibration
    from headd.calibration.head import (
        POSES,
        check_poses,
        from_simulator,
        read_poses,
    )
    from headd.calibration.headfit import PairPrior, fit_head
    from headd.calibration.verdict import head_verdict

    config = load_config(args.config)
    require_whole_head(config, "axes")
    model = config.model
    if not (args.board_distance > 0):
        raise CalibrationError(f"--board-distance {args.board_distance:g}: the board's "
                               "distance must be positive")
    cal = load_calibration(args.calibration, config.head.name, model.name,
                           (model.camera.width, model.camera.height))
    poses = read_poses(args.poses) if args.poses else list(POSES)
    check_poses(poses)
    assumed = check_cameras(cal, args.calibration, camera_identity(config, args.unit))
    if assumed:
        progress(assumed)
    each = pose_lines(args, len(poses))
    if args.unit is None:
        with stopping_on_signals():
            views = live_head_views(config, cal, poses, args.board_distance, each)
    else:
        views = from_simulator(args.unit, cal, model, poses, progress, args.board_distance,
                               pose_progress=each)
    progress(f"fitting the head's kinematics to {len(views)} poses")
    # The camera calibration's pair was taken at the homed pose: encoders at zero.
    prior = PairPrior(cal.stereo.R, cal.stereo.T.ravel(), dict.fromkeys(model.axes, 0.0))
    fit = fit_head(model, views, cal.board, args.board_distance, prior,
                   camera_rms_px=max(cal.left.rms_px, cal.right.rms_px))
    fit = replace(fit, date=datetime.now(UTC).isoformat(timespec="seconds"))
    summary = fit.summary()
    if args.out:
        write_calibration(args.out, replace(cal, kinematics=fit))
        summary["out"] = args.out
    report(summary, head_text(summary), head_verdict(fit), args.json, progress)
    return 0


def live_head_views(config: Any, calibration: Any, poses: Any, distance_mm: float,
                    pose_progress: Callable[[str], None]) -> Any:
    """The views of the config's own head through ``poses`` (a simulated one only in its
    'board' scene, checked before the head moves)."""
    from headd.assembly import assemble
    from headd.calibration.head import check_simulated_board, from_head

    check_simulated_board(config, distance_mm)
    return from_head(assemble(config, calibrated=False), calibration, poses, progress,
                     distance_mm, name=config.head.name, pose_progress=pose_progress)


def pose_lines(args: argparse.Namespace, poses: int) -> Callable[[str], None]:
    """Where a pose's progress line goes: a line each with ``-v``, else the status line
    (rewritten in place on a terminal; elsewhere about four lines in all)."""
    if args.verbose:
        return progress
    return every_nth(progress.status, 1 if progress.tty else -(-poses // 4), poses)


def bump_option(text: str) -> tuple[str, float]:
    side, _, deg = text.partition(":")
    try:
        value = float(deg)
    except ValueError:
        value = float("nan")
    if side not in ("left", "right") or not (abs(value) < 10):
        raise argparse.ArgumentTypeError(f"{text!r}: give SIDE:DEG, SIDE left or right, "
                                         "|DEG| < 10")
    return side, value


def cmd_calibrate_check(args: argparse.Namespace) -> int:
    from headd.calibration.camera import load_calibration
    from headd.calibration.errors import CalibrationError
    from headd.calibration.file import check_cameras
    from headd.calibration.head import CHECK_POSES, check, from_simulator
    from headd.calibration.verdict import check_verdict
    from headd.cli.output import EXIT_FAILURE

    config = load_config(args.config)
    require_whole_head(config, "axes")
    model = config.model
    if args.bump is not None and args.unit in (None, 0):
        raise CalibrationError("--bump knocks a simulated unit's camera: give --unit N, "
                               "N >= 1 (unit 0 is the head model itself)")
    cal = load_calibration(args.calibration, config.head.name, model.name,
                           (model.camera.width, model.camera.height))
    assumed = check_cameras(cal, args.calibration, camera_identity(config, args.unit))
    if cal.kinematics is None:
        raise CalibrationError(f"calibration file {args.calibration} has no "
                               "[head_calibration]: run headd calibrate head --out first")
    if assumed:
        progress(assumed)
    distance = cal.kinematics.board_distance_mm
    each = pose_lines(args, len(CHECK_POSES))
    if args.unit is None:
        with stopping_on_signals():
            views = live_head_views(config, cal, CHECK_POSES, distance, each)
    else:
        views = from_simulator(args.unit, cal, model, CHECK_POSES, progress, distance,
                               bump=args.bump, pose_progress=each)
    result = check(cal, model, views)
    verdict = check_verdict(result)
    report(result, check_text(result), verdict, args.json, progress)
    return 0 if verdict.good else EXIT_FAILURE


def _add_head_source(p: argparse.ArgumentParser, calibration_help: str) -> None:
    """``--calibration``, and the head that ``calibrate head`` and ``check`` move: the
    simulator's unit (``--unit``) or the config's own."""
    p.add_argument("--calibration", required=True, metavar="FILE", help=calibration_help)
    p.add_argument("--unit", type=unit_number, metavar="N", help="the built-in simulator of "
                   "unit N (0: the ideal head), its board fixed in the scene; without it, the "
                   "config's own head: its controller homes and moves the axes")
    p.add_argument("--config", help="the head's config file (its head name, model, "
                   "controller and cameras); default: the built-in simulator")


def _add_verbose(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("-v", "--verbose", action="store_true", help=what)


def _add_json(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="the summary as JSON on stdout (the "
                   "verdict in it, and its line last on stderr)")


def add_commands(sub: Any) -> None:
    p = sub.add_parser("calibrate", help="calibrate the head's cameras from views of a "
                       "chessboard")
    csub = p.add_subparsers(dest="calibrate_command", required=True, metavar="WHAT")
    c = csub.add_parser(
        "cameras", help="intrinsics and distortion of each camera, and the pair's extrinsics",
        description="Each camera's intrinsics and distortion (cv2.calibrateCamera) and the "
        "pair's extrinsics at the pose of the views (cv2.stereoCalibrate), from views of a "
        "chessboard: saved pairs (--images), the built-in simulator (--unit), or by default "
        "the live cameras of --config, grabbing a pair whenever the board is seen sharp in "
        "both and somewhere new. Prints a short summary (JSON with --json) ending with the "
        "verdict, good or redo: why; progress and the images' coverage on stderr.")
    source = c.add_mutually_exclusive_group()
    source.add_argument("--images", metavar="DIR", help="saved pairs: left<name>.<ext> "
                        "beside right<name>.<ext> (other files are ignored)")
    source.add_argument("--unit", type=unit_number, metavar="N", help="the built-in simulator of "
                        "unit N (0: the ideal head) shows the board at scripted poses")
    c.add_argument("--config", help="the head's config file: its cameras (when neither "
                   "--images nor --unit is given), its head name and model (recorded in the "
                   "file); default: the built-in simulator")
    c.add_argument("--pattern", default=DEFAULT_PATTERN, metavar="COLSxROWS",
                   help="the board's inner corners (default: %(default)s)")
    c.add_argument("--square-mm", type=float, default=DEFAULT_SQUARE_MM, metavar="MM",
                   help="the side of its squares [mm] (default: %(default)g)")
    c.add_argument("--views", type=positive_int, default=20, help="live cameras: stop after "
                   "this many views, of one camera or both (default: %(default)s; Ctrl-C stops "
                   "with those taken)")
    c.add_argument("--seconds", type=float, help="live cameras: stop after this long")
    c.add_argument("--out", metavar="FILE", help="write the calibration file (TOML, "
                   "docs/calibration.md)")
    c.add_argument("--camera-info", metavar="DIR", help="write left.yaml and right.yaml in "
                   "ROS camera_info format to DIR (made if missing)")
    _add_verbose(c, "a progress line a view (where the board was found) instead of the "
                 "coverage as it grows")
    _add_json(c)
    c.set_defaults(func=cmd_calibrate_cameras)

    h = csub.add_parser(
        "head", help="the head's kinematics: encoder zeros, camera mountings, baseline",
        description="With the cameras calibrated (--calibration), move the head through a "
        "set of poses while both cameras watch a chessboard standing still --board-distance "
        "mm straight ahead of the base, facing it, upright; fit the encoder zero offsets "
        "of all four axes, each camera's mounting on its vergence axis, the baseline and "
        "the pan axis's lean to the corners by nonlinear least squares "
        "(docs/calibration.md). Prints a short summary (JSON with --json) ending with the "
        "verdict, good or redo: why; progress on stderr.")
    _add_head_source(h, "the cameras' calibration file (headd calibrate cameras --out)")
    h.add_argument("--poses", metavar="FILE", help="the poses: four encoder readings a line "
                   "(pan tilt left_vergence right_vergence, deg); default: 24 built-in ones")
    h.add_argument("--board-distance", type=float, default=BOARD_DISTANCE_MM, metavar="MM",
                   help="the board's corner grid's centre straight ahead of the pan axis at "
                   "the tilt axis's height [mm] (default: %(default)g)")
    h.add_argument("--out", metavar="FILE", help="write the calibration file with its "
                   "[head_calibration] table (it may be --calibration's own file)")
    _add_verbose(h, "a progress line a pose (else the status line)")
    _add_json(h)
    h.set_defaults(func=cmd_calibrate_head)

    k = csub.add_parser(
        "check", help="whether a stored calibration still holds, from a few fresh views",
        description="Move the head through 6 poses with the board where the head's "
        "calibration had it, and compare the corners with where the stored calibration "
        "puts them: it holds while their RMS is within 3 times the calibration's own "
        "residual (at least 0.15 px). Prints the corners' RMS (JSON with --json) and the verdict; "
        "exit 1 when it does not hold.")
    _add_head_source(k, "the calibration file with its [head_calibration] (headd calibrate "
                     "head --out)")
    k.add_argument("--bump", type=bump_option, metavar="SIDE:DEG", help="simulator: knock the "
                   "left or right camera round on its mounting by DEG first (a camera moved "
                   "after calibration)")
    _add_verbose(k, "a progress line a pose (else the status line)")
    _add_json(k)
    k.set_defaults(func=cmd_calibrate_check)
