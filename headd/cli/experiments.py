"""``headd experiment step-response|error-model|linear-unit``: the papers' experiments on
the simulated head."""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from headd.cli.figures import (
    add_figure_options,
    add_figures_options,
    figures_directory,
    say_written,
    write_figure,
)
from headd.cli.options import (
    add_calibration_option,
    positive_int,
    textures_option,
    unit_option,
)
from headd.cli.output import fail
from headd.config import (
    HeadSection,
    default_config,
    load_config,
    settings_of,
    with_calibration,
)


def cmd_step_response(args: argparse.Namespace) -> int:
    from headd.backends import check_assembly
    from headd.experiments.plots import line_plot
    from headd.experiments.step_response import StepSettings, step_response

    # The file is checked against the built-in simulator's head before anything runs.
    check_assembly(with_calibration(default_config(), args.calibration))
    result = step_response(StepSettings(distance_mm=args.distance, offset_px=args.offset,
                                        cycles=args.cycles, seed=args.seed, unit=args.unit,
                                        calibration=args.calibration))
    series = {f"{r['preset']}, noise {r['noise']:.0%}": (
        list(range(len(r["true_dc_px"]))), [abs(d) for d in r["true_dc_px"]])
        for r in result["runs"]}
    plot, plot_failed = write_figure(args, lambda path: line_plot(
        series, path, title="Vergence step response in the closed simulated loop "
        f"({args.offset:g} px, plane at {args.distance / 1000:g} m)", xlabel="cycle (40 ms)",
        ylabel="|Dc| [px]", ylim=(0, args.offset * 1.05)))
    result["plot"] = plot
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"{'preset':>6} {'noise':>6} {'to |Dc|<0.5px':>14} {'to 5 %':>8} "
              f"{'converged':>10}")
        for r in result["runs"]:
            def fmt(k: int | None) -> str:
                return "-" if k is None else f"{k} ({k * result['cycle_s']:.2f} s)"
            print(f"{r['preset']:>6} {r['noise']:>6.0%} {fmt(r['cycles_to_half_px']):>14} "
                  f"{fmt(r['cycles_to_5_percent']):>8} {fmt(r['cycles_to_converged']):>10}")
    say_written("curves", [plot] if plot else [], args.json)
    return fail("experiment step-response", plot_failed) if plot_failed else 0


def cmd_error_model(args: argparse.Namespace) -> int:
    from headd.depth.error_model import cue_geometry, model_tolerances, table_ii
    from headd.drivers.model import head_model

    config = load_config(args.config)
    model = head_model(args.model) if args.model else config.model
    geometry = cue_geometry(model, args.object_width)
    tolerances = model_tolerances(model)
    table = table_ii(geometry, tolerances)
    if args.json:
        print(json.dumps(table, indent=2))
        return 0
    print(f"Theoretical maximum errors [mm], head {model.name} (b = "
          f"{geometry.baseline_mm:g} mm, f = {geometry.focal_mm:g} mm, r = "
          f"{geometry.rotation_mm:g} mm, {tolerances.vergence_deg:g} deg a vergence count), "
          "averaged over each range:")
    print(f"{'':10} {'near':>8} {'middle':>8} {'far':>8}")
    for cue, label in (("vergence", "Vergence"), ("fs", "FS"), ("sd", "SD")):
        print(f"{label:10} " + " ".join(f"{table[r][cue]:8.2f}" for r in table))
    return 0


def _progress_bar(start: float) -> Any:
    def progress(done: int, total: int) -> None:
        width = 30
        filled = int(width * done / total) if total else width
        sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} samples, "
                         f"{time.monotonic() - start:.0f} s")
        sys.stderr.flush()
    return progress


def _print_table_i(args: argparse.Namespace, table: dict, samples: list) -> None:
    """Table I as measured, each cell beside the paper's (Interaction Range Table I)."""
    from headd.experiments.linear_unit import METHODS, PAPER_TABLE_I

    failed = sum(1 for s in samples if s.cycles < 0)
    head = "ideal humanoid head" if args.unit == 0 else f"humanoid unit {args.unit}"
    head += f", calibrated by {args.calibration}" if args.calibration else ""
    head += f", {args.textures} textures"
    print(f"Table I on the simulator ({head}): {len(samples)} samples ({args.objects} "
          f"objects x {args.positions} positions, seed {args.seed}), {failed} fixations not "
          f"converged; error of the mean over the objects, mean (std) in mm, beside the "
          f"paper's:")
    print(f"{'':16}" + "".join(f"{r:>15}{'paper':>15}" for r in table))
    for m in METHODS:
        cells = []
        for r in table:
            cell = table[r][m]
            std = "-" if cell["std"] is None else f"{cell['std']:.1f}"
            paper = PAPER_TABLE_I.get(m, {}).get(r)
            cells.append(("-" if cell["mean"] is None else f"{cell['mean']:.1f} ({std})")
                         .rjust(15)
                         + ("-" if paper is None else f"{paper[0]:.1f} ({paper[1]:.1f})")
                         .rjust(15))
        print(f"{m:16}" + "".join(cells))


def cmd_linear_unit(args: argparse.Namespace) -> int:
    from headd.drivers.model import HUMANOID
    from headd.experiments.linear_unit import (
        run_linear_unit,
        table_i,
        write_table_i_figures,
    )
    from headd.pictures import ImageWriteError
    from headd.simrig import rig_config

    # Checked here, before the workers start: a file of another head fails in one line.
    rig_config(HUMANOID, args.calibration)
    start = time.monotonic()
    samples = run_linear_unit(positions=args.positions, objects=args.objects, seed=args.seed,
                              workers=args.workers, unit=args.unit,
                              calibration=args.calibration, textures=args.textures,
                              progress=None if args.quiet else _progress_bar(start))
    if not args.quiet:
        sys.stderr.write("\n")
    table = table_i(samples)
    figures: list[str] = []
    figures_failed = None
    directory = figures_directory(args)
    if directory is not None:
        try:
            figures = write_table_i_figures(samples, directory)
        except ImageWriteError as err:
            figures_failed = str(err)
    if args.json:
        print(json.dumps(table, indent=2))
    else:
        _print_table_i(args, table, samples)
    say_written("figure", figures, args.json)
    sys.stderr.write(f"{len(samples)} samples in {time.monotonic() - start:.1f} s\n")
    return fail("experiment linear-unit", figures_failed) if figures_failed else 0


def add_commands(sub: Any) -> None:
    p = sub.add_parser("experiment", help="reproduce an experiment of the papers")
    esub = p.add_subparsers(dest="experiment", required=True, metavar="NAME")
    e = esub.add_parser("step-response", help="Fig. 8 in the closed simulated loop")
    e.add_argument("--distance", type=float, default=2000.0, help="of the plane [mm]")
    e.add_argument("--offset", type=float, default=100.0, help="starting disparity [px]")
    e.add_argument("--cycles", type=int, default=30)
    e.add_argument("--seed", type=int, default=0)
    unit_option(e)
    add_calibration_option(e)
    e.add_argument("--json", action="store_true")
    add_figure_options(e, "step-response.png", "curves")
    e.set_defaults(func=cmd_step_response)
    e = esub.add_parser("error-model", help="Interaction Range Table II: the cues' "
                        "theoretical errors")
    e.add_argument("--config", help="config whose head model gives the parameters")
    e.add_argument("--model", choices=settings_of(HeadSection)["model"].choices,
                   help="a head preset instead of the config's model (seed001: the older name "
                   "of humanoid)")
    e.add_argument("--object-width", type=float, default=90.0,
                   help="W [mm] (Interaction Range: 90)")
    e.add_argument("--json", action="store_true")
    e.set_defaults(func=cmd_error_model)
    e = esub.add_parser("linear-unit", help="Interaction Range Table I: the cues and their "
                        "fusion on ten objects at random distances")
    e.add_argument("--seed", type=int, default=0, help="positions, objects and textures")
    e.add_argument("--positions", type=positive_int, default=100, help="per object")
    e.add_argument("--objects", type=positive_int, default=10, choices=range(1, 11),
                   metavar="1..10", help="how many of the ten objects")
    e.add_argument("--workers", type=positive_int, default=None,
                   help="processes (default: one per core)")
    unit_option(e)
    textures_option(e)
    add_calibration_option(e)
    add_figures_options(e)
    e.add_argument("--json", action="store_true", help="Table I as JSON")
    e.add_argument("--quiet", action="store_true", help="no progress bar")
    e.set_defaults(func=cmd_linear_unit)
