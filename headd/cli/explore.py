"""``headd explore``: the action-perception cycle, on the daemon or (``--scene``) on the
in-process simulator; and the depth table it prints, which ``headd run --once`` prints
too."""

from __future__ import annotations

import argparse
import json
import sys
import threading
from typing import Any

from headd.cli.figures import add_figure_options, say_written, write_figure
from headd.cli.options import (
    add_calibration_option,
    client_of,
    client_options,
    degree_range,
    textures_option,
    unit_option,
)
from headd.cli.output import EXIT_FAILURE, fail
from headd.cli.owned import stop_own, stopping_what_it_started
from headd.config import (
    ConfigError,
    DaemonSection,
    SimSection,
    settings_of,
)


def depth_table(points: list[dict], summary: str, most_rows: int | None = None) -> str:
    """The depth table, like Hansen & Sommer's: one row per measured direction (at most
    ``most_rows``, spread evenly over the azimuth, and a line that says so)."""
    lines = [f"{'azimuth':>8} {'elev':>6} {'Z [m]':>8} {'true Z [m]':>11} {'error':>8} "
             f"{'cycles':>6}"]
    rows = sorted(points, key=lambda p: p["azimuth_deg"])
    if most_rows is not None and len(rows) > most_rows:
        step = (len(rows) - 1) / (most_rows - 1)
        rows = [rows[round(i * step)] for i in range(most_rows)]
    for p in rows:
        z_true = p.get("z_true_mm")
        true = "-" if z_true is None else f"{z_true / 1000:.3f}"
        err = "-" if z_true is None else f"{100 * abs(p['z_mm'] - z_true) / z_true:.2f} %"
        lines.append(f"{p['azimuth_deg']:8.1f} {p['elevation_deg']:6.1f} {p['z_mm'] / 1000:8.3f} "
                     f"{true:>11} {err:>8} {p['cycles']:6d}")
    if len(rows) < len(points):
        lines.append(f"({len(rows)} of the {len(points)} points, evenly over the azimuth; "
                     "all of them: --json)")
    lines.append(summary)
    return "\n".join(lines)


# A client's table fits 25 lines a person reads: the header, these rows, a note, the summary
# and the figure's path.
TABLE_ROWS = 21


def depth_summary(result: Any) -> str:
    """The last line of the table: the outcome, the errors against the truth, the time."""
    errors = sorted(p.relative_error for p in result.points if p.relative_error is not None)
    summary = result.outcome
    if errors:
        summary += (f"; error median {100 * errors[len(errors) // 2]:.2f} %, worst "
                    f"{100 * errors[-1]:.2f} %")
    return summary + f"; {result.seconds:.1f} s of head time, {result.cycles} vergence cycles"


def cmd_explore(args: argparse.Namespace) -> int:
    if args.scene is None and args.calibration is not None:
        # The daemon's cameras are calibrated by its own config, not by its client.
        raise ConfigError("--calibration goes with --scene; the daemon's cameras use its "
                          "calibration.file (or headd run --calibration)")
    if args.scene is None and args.textures != settings_of(SimSection)["textures"].default:
        raise ConfigError("--textures goes with --scene; the daemon's simulated cameras use "
                          "its sim.textures")
    if args.replay is not None or args.config is not None:
        if args.scene is not None:
            raise ConfigError("--scene runs the built-in simulator: not with --replay or "
                              "--config")
        return explore_replay(args)
    region = DaemonSection()
    args.azimuth = args.azimuth or region.azimuth
    args.elevation = args.elevation or region.elevation
    return explore_here(args) if args.scene is not None else explore_on_the_daemon(args)


def replay_config(args: argparse.Namespace) -> Any:
    """The config of a replay: ``--config`` (the recorded daemon's), its backends the
    replay ones on ``--replay BAG`` if given."""
    from dataclasses import replace

    from headd.config import load_config, parse_config

    config = load_config(args.config)
    if args.replay is not None:
        data = config.to_dict()
        data["motion"]["backend"] = data["cameras"]["backend"] = "replay"
        data["replay"]["bag"] = args.replay
        config = replace(parse_config(data, source=config.source), source=config.source)
    if config.motion.backend != "replay":
        raise ConfigError(f"headd explore runs on the daemon, on --scene, or on a replay: "
                          f"--config {args.config} has motion.backend = "
                          f"{config.motion.backend!r} (give --replay BAG, or set "
                          "motion.backend = \"replay\" and replay.bag)")
    return config


def explore_replay(args: argparse.Namespace) -> int:
    """On a recording (``headd record --images``): the explorer again on its frames and
    joints, the table (or JSON) of what it measures, beside what the daemon measured."""
    from headd.assembly import open_head
    from headd.explorer import Explorer, ExploreResult, ExploreSettings
    from headd.ros2.bag import BagError, bag_topics, read_messages
    from headd.ros2.replay import ReplayEnded

    config = replay_config(args)
    region = config.daemon
    settings = ExploreSettings(azimuth=args.azimuth or region.azimuth,
                               elevation=args.elevation or region.elevation)
    measured: list = []
    with open_head(config) as head:
        timeline = head.cameras.timeline
        head.motion.activate()
        explorer = Explorer(head.aiming, head.cameras, head.model, head.clock, settings,
                            on_point=measured.append)
        try:
            result = explorer.explore()
        except ReplayEnded as err:          # a vision that wanted more frames than there are
            result = ExploreResult(points=measured, cycles=explorer.cycles, outcome=str(err))
    bag = config.replay.bag
    points = [t for t in bag_topics(bag) if t.endswith("/depth/point")]
    try:
        recorded = [json.loads(m.data) for _, _, m in read_messages(bag, points)]
    except ValueError as err:
        raise BagError(f"{bag}: a recorded depth/point is not headd's JSON: {err}") from None
    summary = (f"{result.outcome}; {timeline.grabbed} recorded frames; the daemon measured "
               f"{len(recorded)} points")
    if args.json:
        out = result.to_json()
        out.update({"bag": bag, "frames": timeline.grabbed, "recorded": recorded,
                    "summary": summary})
        print(json.dumps(out, indent=2))
    else:
        print(depth_table([p.to_json() for p in result.points], summary))
    return 0 if result.points else EXIT_FAILURE


def explore_here(args: argparse.Namespace) -> int:
    """On the in-process simulator: the table (or JSON) and the polar depth plot."""
    from headd.control import GAIN_PRESETS
    from headd.explorer import Explorer, ExploreSettings
    from headd.simrig import SimRig

    settings = ExploreSettings(azimuth=args.azimuth, elevation=args.elevation,
                               gains=GAIN_PRESETS[args.preset])
    # The file is checked against the built-in simulator's head before anything runs.
    with SimRig.build(args.scene, seed=args.seed, plane_distance_mm=args.distance,
                      unit=args.unit, textures=args.textures,
                      calibration=args.calibration) as rig:
        head = rig.assembled
        result = Explorer(head.aiming, head.cameras, head.model, head.clock, settings,
                          truth=head.truth).explore()
    summary = depth_summary(result)
    plot, plot_failed = write_polar_plot(
        args, [p.to_json() for p in result.points],
        f"Z(gamma) of the simulated {args.scene}, azimuth {args.azimuth[0]:g}.."
        f"{args.azimuth[1]:g} deg")
    if args.json:
        out = result.to_json()
        out.update({"scene": args.scene, "textures": args.textures, "preset": args.preset,
                    "plot": plot,
                    "summary": summary})
        print(json.dumps(out, indent=2))
    else:
        print(depth_table([p.to_json() for p in result.points], summary))
    say_written("polar plot", [plot] if plot else [], args.json)
    if plot_failed:
        return fail("explore", plot_failed)
    return 0 if result.points else EXIT_FAILURE


class ExploreProgress:
    """A job of the daemon as it goes, from its depth/point and depth/map samples: the
    points, the views done, and how it ended; a progress bar on stderr."""

    def __init__(self) -> None:
        self.job: int | None = None
        self.points: list[dict] = []
        self.views = (0, 0)
        self.status: str | None = None
        self.outcome = ""
        self.finished = threading.Event()

    def start(self, job: int) -> None:
        self.job = job
        self.show()

    def on_point(self, key: str, message: dict) -> None:
        if self.job is not None and message.get("job") == self.job:
            self.points.append(message)
            self.show()

    def on_map(self, key: str, message: dict) -> None:
        if self.job is None or message.get("job") != self.job:
            return
        self.views = (message.get("views_done", 0), message.get("views", 0))
        self.show()
        if message.get("status") != "running":          # done, stopped or failed
            self.status = message.get("status")
            self.outcome = message.get("outcome", "")
            self.finished.set()

    def show(self) -> None:
        done, total = self.views
        width = 30
        filled = int(width * done / total) if total else 0
        sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] view {done}/{total}, "
                         f"{len(self.points)} points")
        sys.stderr.flush()


def explore_on_the_daemon(args: argparse.Namespace) -> int:
    """Ask the daemon to explore, show the points as they come, print the table."""
    client = client_of(args)
    job = ExploreProgress()
    subs = [client.subscribe(f"headd/{args.head}/depth/point", job.on_point),
            client.subscribe(f"headd/{args.head}/depth/map", job.on_map)]
    try:
        # Interrupted, or the job not ended in time: the job it started is stopped.
        with stopping_what_it_started(client, "explore", args.timeout, lambda: job.job):
            reply = client.call("explore", {"azimuth": list(args.azimuth),
                                            "elevation": list(args.elevation)},
                                timeout_s=args.timeout)
            job.start(reply["job"])
            finished = job.finished.wait(timeout=args.seconds)
            sys.stderr.write("\n")
            if not finished:
                _, done = stop_own(client, "explore", 0, job.job)
                return fail("explore", f"job {job.job} did not finish within "
                            f"{args.seconds:g} s; {done}")
    finally:
        for sub in subs:
            sub.undeclare()
        client.close()
    plot, plot_failed = (write_polar_plot(args, job.points, f"Z(gamma) of job {job.job} of "
                                          f"head {args.head}") if job.points else (None, None))
    if args.json:
        print(json.dumps({"job": job.job, "status": job.status, "outcome": job.outcome,
                          "points": job.points, "plot": plot}, indent=2))
    else:
        print(depth_table(job.points, job.outcome or f"{len(job.points)} points",
                          most_rows=TABLE_ROWS))
    say_written("polar plot", [plot] if plot else [], args.json)
    if plot_failed:
        return fail("explore", plot_failed)
    return 0 if job.points and job.status == "done" else EXIT_FAILURE


def write_polar_plot(args: argparse.Namespace, points: list[dict], title: str
                     ) -> tuple[str | None, str | None]:
    """The polar depth plot of ``points`` (headd/depth-point/1, their true depths where
    the simulator gave them) where the figure options say: (its path or None, why it
    could not be written or None)."""
    from headd.experiments.plots import polar_depth_plot

    return write_figure(args, lambda path: polar_depth_plot(
        [(p["azimuth_deg"], p["z_mm"]) for p in points], path,
        truth=[(p["azimuth_deg"], p["z_true_mm"]) for p in points if p.get("z_true_mm")],
        title=title))


def add_commands(sub: Any) -> None:
    p = sub.add_parser("explore", help="explore with gaze and vergence and print the depth "
                       "table (Hansen & Sommer §5): in-process with --scene, else on the daemon")
    from headd.backends import assembly_names

    p.add_argument("--scene", choices=assembly_names()["cameras.scene"],
                   help="run the in-process simulator on this scene")
    p.add_argument("--replay", metavar="BAG", help="run in-process on a recording (headd "
                   "record --images): its frames and joint angles, the motion read-only")
    p.add_argument("--config", help="the recorded daemon's config (its head model, region and "
                   "calibration), for --replay; or a config whose motion.backend is \"replay\"")
    client_options(p)
    p.add_argument("--seconds", type=float, default=600.0, help="client: longest wait")
    p.add_argument("--azimuth", type=degree_range, metavar="A:B", help="the region's azimuth "
                   "(default daemon.azimuth, of --config with --replay)")
    p.add_argument("--elevation", type=degree_range, metavar="C:D")
    p.add_argument("--preset", choices=("fast", "paper"), default="fast",
                   help="vergence gains: ours (Kp=1) or the paper's (Kp=0.3, Kd=0.05)")
    p.add_argument("--distance", type=float, default=2000.0, help="plane scene: distance [mm]")
    p.add_argument("--seed", type=int, default=0, help="scene textures")
    textures_option(p)
    add_calibration_option(p)
    unit_option(p)
    p.add_argument("--json", action="store_true", help="machine-readable output")
    add_figure_options(p, "explore.png", "polar depth plot (Fig. 12)")
    p.set_defaults(func=cmd_explore)
