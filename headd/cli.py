"""The ``headd`` command line."""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import re
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from headd.drivers.errors import HeadError
from headd import __version__
from headd.config import (CamerasSection, ConfigError, DaemonSection, HeadSection, ZenohSection,
                          load_config, read_secret, settings_of, to_toml)

EXIT_FAILURE = 1
EXIT_CONFIG = 2
EXIT_READER_GONE = 128 + signal.SIGPIPE     # as if SIGPIPE had ended it, like any filter


def _fail(command: str, message: str, code: int = EXIT_FAILURE) -> int:
    print(f"headd {command}: {message}", file=sys.stderr)
    return code


class OutputError(Exception):
    """The standard output cannot be written: the reader has gone, or the disk is full."""

    def __init__(self, err: OSError) -> None:
        super().__init__(err.strerror or str(err))
        self.broken_pipe = isinstance(err, BrokenPipeError)


class _Output:
    """``sys.stdout`` while a command runs: a write or flush that fails raises
    :class:`OutputError` (on any thread), which :func:`main` turns into an exit at once."""

    def __init__(self, stream: Any) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except OSError as err:
            raise OutputError(err) from None

    def flush(self) -> None:
        try:
            self._stream.flush()
        except OSError as err:
            raise OutputError(err) from None

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


def _output_failed(command: str, err: OutputError) -> int:
    """End a command whose output cannot be written: silently when the reader has gone,
    else in one line. What is still buffered goes to /dev/null, so that the interpreter's
    own flush at exit does not fail (and print a traceback) once more."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.__stdout__.fileno())
        os.close(devnull)
    except (OSError, AttributeError, ValueError):
        pass
    if err.broken_pipe:
        return EXIT_READER_GONE
    return _fail(command, f"cannot write the output: {err}")


def cmd_probe(args: argparse.Namespace) -> int:
    from headd.backends import make_motion

    config = load_config(args.config)
    motion = make_motion(config)
    try:
        info = motion.open()
        states = motion.read_state()
    finally:
        motion.close()
    print(json.dumps({"controller": info.to_json(),
                      "axes": {name: s.to_json() for name, s in states.items()}}, indent=2))
    return 0


def cmd_sim(args: argparse.Namespace) -> int:
    from headd.drivers.clock import WALL_CLOCK
    from headd.sim.mechanics import SimHead

    config = load_config(args.config)
    head = SimHead(config.model, WALL_CLOCK)
    baudrate = args.baudrate or config.motion.baudrate
    emulate_line = not args.no_line_emulation
    server: Any
    if args.modbus:
        from headd.sim.modbus_server import ModbusServer

        server = ModbusServer(head, tcp_port=args.modbus_port, baudrate=baudrate,
                              emulate_line=emulate_line, link_path=args.link)
    else:
        from headd.sim.pmac_server import PmacServer

        server = PmacServer(head, baudrate=baudrate, emulate_line=emulate_line,
                            link_path=args.link)
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    server.start()
    try:
        if args.modbus:
            # A pty takes no parity: the simulated RTU line is 8N1.
            info = {"modbus_tcp": server.tcp_address, "modbus_rtu": server.rtu_path,
                    "link": args.link, "baudrate": baudrate, "parity": "N",
                    "devices": {str(m): name for m, name in server.device_ids.items()}}
        else:
            info = {"serial": server.path, "link": args.link, "baudrate": server.baudrate,
                    "motors": {str(a.motor): a.name for a in config.model.axes.values()}}
        print(json.dumps({**info, "head_model": config.model.name}), flush=True)
        threading.Thread(target=_serve_fault_commands, args=(server,), name="sim-faults",
                         daemon=True).start()
        done.wait()
    finally:
        server.stop()
    return 0


def _serve_fault_commands(server: Any) -> None:
    """One fault command a line from stdin, one JSON answer a line on stdout; at the end
    of stdin the simulator goes on serving."""
    from headd.sim.faults import answer_fault_line

    if sys.stdin is None:
        return
    try:
        for line in sys.stdin:
            answer = answer_fault_line(server, line)
            if answer is not None:
                print(json.dumps(answer), flush=True)
    except (OSError, ValueError) as err:     # stdout or stdin gone: faults end, serving not
        logging.getLogger(__name__).debug("fault commands: %s", err)


def _sim_epilog() -> str:
    from headd.sim.faults import MODBUS_COMMANDS, usage

    return ("While it runs, it reads fault commands on stdin, one a line, and answers each\n"
            "with one JSON line on stdout ({\"ok\": true, \"fault\": \"err 3\", ...} or\n"
            "{\"ok\": false, \"error\": \"...\"}); the end of stdin does not stop it:\n"
            f"{usage()}\n"
            f"With --modbus only {', '.join(MODBUS_COMMANDS)} apply (a pulled cable: no bytes\n"
            "on the RTU pty, exception 11 on TCP); the others are refused.")


def cmd_config_check(args: argparse.Namespace) -> int:
    config = load_config(args.file)
    print(f"{args.file}: ok (head {config.head.name!r}, model {config.head.model}, "
          f"motion backend {config.motion.backend}, cameras {config.cameras.backend})")
    return 0


def cmd_config_show(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    print(f"# effective configuration from {config.source}")
    print(to_toml(config.to_dict()), end="")
    return 0


def cmd_config_doc(args: argparse.Namespace) -> int:
    """The reference of every key as Markdown: docs/config.md."""
    from headd.config.doc import config_markdown

    print(config_markdown(), end="")
    return 0


def cmd_config_router_acl(args: argparse.Namespace) -> int:
    """The access_control block of a router that logs in to this daemon (zenoh.routers)."""
    from headd.bus.access import router_access_control
    from headd.config import read_users

    config = load_config(args.config)
    z = config.zenoh
    if not z.users_file:
        raise ConfigError("zenoh.users_file is not set: without logins a router cannot tell "
                          "an operator from anyone else", key="zenoh.users_file",
                          source=config.source)
    acl = router_access_control(read_users(z.users_file), z.operators, z.routers)
    print(json.dumps({"access_control": acl}, indent=2))
    return 0


def cmd_vision(args: argparse.Namespace) -> int:
    import cv2

    from headd.vision.figures import write_level_figures
    from headd.vision.synthetic import shifted_pair, to_uint8

    if args.synthetic is not None:
        if args.left or args.right:
            raise ConfigError("give either LEFT RIGHT images or --synthetic, not both")
        left, right = (to_uint8(x) for x in shifted_pair(args.synthetic))
    else:
        if not (args.left and args.right):
            raise ConfigError("give LEFT and RIGHT images (or --synthetic DISPARITY)")
        images = []
        for path in (args.left, args.right):
            image = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
            if image is None:
                raise ConfigError(f"cannot read image {path!r}")
            images.append(image)
        left, right = images
    try:
        written = write_level_figures(left, right, args.out, levels=args.levels)
    except ValueError as err:
        raise ConfigError(str(err)) from err
    print(json.dumps({"out": args.out, "files": [p.name for p in written]}))
    return 0


def _range(text: str) -> tuple[float, float]:
    """'A:B' (degrees) for --azimuth and --elevation."""
    try:
        a, b = (float(x) for x in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a range A:B in degrees") from None
    if not (math.isfinite(a) and math.isfinite(b)) or a > b:
        raise argparse.ArgumentTypeError(f"{text!r}: need finite A <= B")
    return a, b


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} is not positive")
    return value


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def _explore_table(points: list[dict], summary: str) -> str:
    """The depth table, like Hansen & Sommer's: one row per measured direction."""
    lines = [f"{'azimuth':>8} {'elev':>6} {'Z [m]':>8} {'true Z [m]':>11} {'error':>8} "
             f"{'cycles':>6}"]
    for p in sorted(points, key=lambda p: p["azimuth_deg"]):
        z_true = p.get("z_true_mm")
        true = "-" if z_true is None else f"{z_true / 1000:.3f}"
        err = "-" if z_true is None else f"{100 * abs(p['z_mm'] - z_true) / z_true:.2f} %"
        lines.append(f"{p['azimuth_deg']:8.1f} {p['elevation_deg']:6.1f} {p['z_mm'] / 1000:8.3f} "
                     f"{true:>11} {err:>8} {p['cycles']:6d}")
    lines.append(summary)
    return "\n".join(lines)


def _summary(result: Any) -> str:
    errors = sorted(p.relative_error for p in result.points if p.relative_error is not None)
    summary = result.outcome
    if errors:
        summary += (f"; error median {100 * errors[len(errors) // 2]:.2f} %, worst "
                    f"{100 * errors[-1]:.2f} %")
    return summary + f"; {result.seconds:.1f} s of head time, {result.cycles} vergence cycles"


def _write_plot(path: str, write: Callable[[], Any]) -> tuple[str | None, str | None]:
    """``write()`` the figure unless ``path`` is 'none': (the path written, None), or
    (None, why not) — the results are still printed, and the command then fails."""
    from headd.pictures import ImageWriteError

    if path == "none":
        return None, None
    try:
        return str(write()), None
    except ImageWriteError as err:
        return None, str(err)


def cmd_explore(args: argparse.Namespace) -> int:
    if args.scene is None:
        return cmd_explore_client(args)
    from headd.control import GAIN_PRESETS
    from headd.explorer import Explorer, ExploreSettings
    from headd.experiments.plots import polar_depth_plot
    from headd.simrig import SimRig

    rig = SimRig.build(args.scene, seed=args.seed, plane_distance_mm=args.distance)
    settings = ExploreSettings(azimuth=args.azimuth, elevation=args.elevation,
                               gains=GAIN_PRESETS[args.preset])
    result = Explorer(rig.motion, rig.cameras, rig.model, rig.clock, settings,
                      truth=rig.truth).explore()
    summary = _summary(result)
    plot, plot_failed = _write_plot(args.plot, lambda: polar_depth_plot(
        [(p.azimuth_deg, p.z_mm) for p in result.points], args.plot,
        truth=[(p.azimuth_deg, p.z_true_mm) for p in result.points if p.z_true_mm],
        title=f"Z(gamma) of the simulated {args.scene}, azimuth {args.azimuth[0]:g}.."
              f"{args.azimuth[1]:g} deg"))
    if args.json:
        out = result.to_json()
        out.update({"scene": args.scene, "preset": args.preset, "plot": plot,
                    "summary": summary})
        print(json.dumps(out, indent=2))
    else:
        print(_explore_table([p.to_json() for p in result.points], summary))
        if plot:
            print(f"polar plot: {plot}")
    if plot_failed:
        return _fail("explore", plot_failed)
    return 0 if result.points else EXIT_FAILURE


# ---- the daemon and its clients ------------------------------------------------------------
def cmd_run(args: argparse.Namespace) -> int:
    import faulthandler

    from headd.daemon import signals
    from headd.daemon import Daemon
    from headd.systemd import Notifier

    config = load_config(args.config)
    # If systemd's watchdog has to abort a hung daemon, the journal shows where each
    # thread was.
    faulthandler.enable()
    daemon = Daemon(config, once=args.once, notifier=Notifier.from_environment())
    ignore_signals = signals.install(daemon.shutdown)

    def announce() -> None:
        if daemon.ready.wait(timeout=120):
            print(f"headd: head {config.head.name!r} serving on "
                  f"{', '.join(config.zenoh.listen) or 'its connections'}", file=sys.stderr,
                  flush=True)
    threading.Thread(target=announce, daemon=True).start()
    code = daemon.run()
    ignore_signals()             # stopped: a late signal must not end the exit by a signal
    if code:
        return _fail("run", daemon.error or "failed")
    if args.once:
        result = daemon.last_result
        if result is None:
            return _fail("run", "the exploration did not run")
        print(_explore_table([p.to_json() for p in result.points], _summary(result)))
        return 0 if result.points else EXIT_FAILURE
    return 0


def _client(args: argparse.Namespace) -> Any:
    from headd.bus import Client

    password = ""
    if args.password_file:
        if not args.user:
            raise ConfigError("--password-file needs --user")
        password = read_secret(args.password_file, "--password-file")
    elif args.user:
        raise ConfigError("--user needs --password-file (a password on the command line "
                          "would show in ps)")
    return Client(args.head, args.connect, user=args.user or "", password=password)


def cmd_call(args: argparse.Namespace) -> int:
    """status, stop, home, fixate: one command, the reply as JSON."""
    payload = None
    if args.command == "fixate":
        payload = {"azimuth_deg": args.azimuth_deg, "elevation_deg": args.elevation_deg}
    client = _client(args)
    try:
        reply = client.call(args.command, payload, timeout_s=args.timeout)
    finally:
        client.close()
    print(json.dumps(reply, indent=2))
    return 0


def cmd_watch(args: argparse.Namespace) -> int:
    client = _client(args)
    keyexpr = args.keyexpr or f"headd/{args.head}/**"
    done = threading.Event()
    count = [0]
    failed: list[OutputError] = []

    def show(key: str, message: dict) -> None:
        if done.is_set():
            return
        try:
            if args.json:
                print(json.dumps({"key": key, **message}), flush=True)
            else:
                body = {k: v for k, v in message.items() if k not in ("schema", "t", "t_mono")}
                text = json.dumps(body, separators=(",", ":"))
                print(f"{time.strftime('%H:%M:%S')} {key} {text[:160]}", flush=True)
        except OutputError as err:           # on Zenoh's thread: the main thread reports it
            failed.append(err)
            done.set()
            return
        count[0] += 1
        if args.count and count[0] >= args.count:
            done.set()

    subscriber = client.subscribe(keyexpr, show)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    try:
        done.wait(timeout=args.seconds)
    finally:
        subscriber.undeclare()
        client.close()
    if failed:
        raise failed[0]
    return 0


def cmd_explore_client(args: argparse.Namespace) -> int:
    """Ask the daemon to explore, show the points as they come, print the table."""
    client = _client(args)
    points: list[dict] = []
    state = {"job": None, "views": (0, 0), "status": None, "outcome": ""}
    finished = threading.Event()

    def on_point(key: str, message: dict) -> None:
        if state["job"] is not None and message.get("job") == state["job"]:
            points.append(message)
            progress()

    def on_map(key: str, message: dict) -> None:
        if state["job"] is None or message.get("job") != state["job"]:
            return
        state["views"] = (message.get("views_done", 0), message.get("views", 0))
        progress()
        if message.get("status") != "running":          # done, stopped or failed
            state["status"] = message.get("status")
            state["outcome"] = message.get("outcome", "")
            finished.set()

    def progress() -> None:
        done, total = state["views"]
        width = 30
        filled = int(width * done / total) if total else 0
        sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] view {done}/{total}, "
                         f"{len(points)} points")
        sys.stderr.flush()

    subs = [client.subscribe(f"headd/{args.head}/depth/point", on_point),
            client.subscribe(f"headd/{args.head}/depth/map", on_map)]
    try:
        reply = client.call("explore", {"azimuth": list(args.azimuth),
                                        "elevation": list(args.elevation)},
                            timeout_s=args.timeout)
        state["job"] = reply["job"]
        progress()
        if not finished.wait(timeout=args.seconds):
            sys.stderr.write("\n")
            return _fail("explore", f"job {state['job']} did not finish within "
                         f"{args.seconds:g} s")
        sys.stderr.write("\n")
    finally:
        for sub in subs:
            sub.undeclare()
        client.close()
    print(_explore_table(points, state["outcome"] or f"{len(points)} points"))
    return 0 if points and state["status"] == "done" else EXIT_FAILURE


def cmd_error_model(args: argparse.Namespace) -> int:
    from headd.drivers.model import head_model
    from headd.depth.error_model import CueGeometry, Tolerances, table_ii

    config = load_config(args.config)
    model = head_model(args.model) if args.model else config.model
    f = model.camera.focal_mm
    geometry = CueGeometry(baseline_mm=model.geometry.baseline_mm, focal_mm=f,
                           rotation_mm=model.geometry.optical_offset_mm - f,
                           pixel_pitch_mm=model.camera.pixel_pitch_mm,
                           object_width_mm=args.object_width)
    resolution = max(model.axes["left_vergence"].resolution_deg,
                     model.axes["right_vergence"].resolution_deg)
    table = table_ii(geometry, Tolerances(vergence_deg=resolution))
    if args.json:
        print(json.dumps(table, indent=2))
        return 0
    print(f"Theoretical maximum errors [mm], head {model.name} (b = "
          f"{geometry.baseline_mm:g} mm, f = {f:g} mm, r = {geometry.rotation_mm:g} mm, "
          f"{resolution:g} deg a vergence count), averaged over each range:")
    print(f"{'':10} {'near':>8} {'middle':>8} {'far':>8}")
    for cue, label in (("vergence", "Vergence"), ("fs", "FS"), ("sd", "SD")):
        print(f"{label:10} " + " ".join(f"{table[r][cue]:8.2f}" for r in table))
    return 0


def cmd_experiment(args: argparse.Namespace) -> int:
    from headd.experiments.step_response import StepSettings, step_response
    from headd.experiments.plots import line_plot

    result = step_response(StepSettings(distance_mm=args.distance, offset_px=args.offset,
                                        cycles=args.cycles, seed=args.seed))
    series = {f"{r['preset']}, noise {r['noise']:.0%}": (
        list(range(len(r["true_dc_px"]))), [abs(d) for d in r["true_dc_px"]])
        for r in result["runs"]}
    plot, plot_failed = _write_plot(args.plot, lambda: line_plot(
        series, args.plot, title="Vergence step response in the closed simulated loop "
        f"({args.offset:g} px, plane at {args.distance / 1000:g} m)", xlabel="cycle (40 ms)",
        ylabel="|Dc| [px]", ylim=(0, args.offset * 1.05)))
    result["plot"] = plot
    if args.json:
        print(json.dumps(result, indent=2))
        return _fail("experiment step-response", plot_failed) if plot_failed else 0
    print(f"{'preset':>6} {'noise':>6} {'to |Dc|<0.5px':>14} {'to 5 %':>8} {'converged':>10}")
    for r in result["runs"]:
        def fmt(k: int | None) -> str:
            return "-" if k is None else f"{k} ({k * result['cycle_s']:.2f} s)"
        print(f"{r['preset']:>6} {r['noise']:>6.0%} {fmt(r['cycles_to_half_px']):>14} "
              f"{fmt(r['cycles_to_5_percent']):>8} {fmt(r['cycles_to_converged']):>10}")
    if plot:
        print(f"curves: {plot}")
    return _fail("experiment step-response", plot_failed) if plot_failed else 0


def cmd_linear_unit(args: argparse.Namespace) -> int:
    from headd.experiments.linear_unit import METHODS, run_linear_unit, table_i, write_table_i_figures

    start = time.monotonic()

    def progress(done: int, total: int) -> None:
        width = 30
        filled = int(width * done / total) if total else width
        sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} samples, "
                         f"{time.monotonic() - start:.0f} s")
        sys.stderr.flush()

    samples = run_linear_unit(positions=args.positions, objects=args.objects, seed=args.seed,
                              workers=args.workers, progress=None if args.quiet else progress)
    if not args.quiet:
        sys.stderr.write("\n")
    table = table_i(samples)
    from headd.pictures import ImageWriteError

    figures: list[str] = []
    figures_failed = None
    if args.plot_dir != "none":
        try:
            figures = write_table_i_figures(samples, args.plot_dir)
        except ImageWriteError as err:
            figures_failed = str(err)
    failed = sum(1 for s in samples if s.cycles < 0)
    if args.json:
        print(json.dumps(table, indent=2))
    else:
        print(f"Table I on the simulator: {len(samples)} samples ({args.objects} objects x "
              f"{args.positions} positions, seed {args.seed}), {failed} fixations not "
              f"converged; error of the mean over the objects, mean (std) in mm:")
        print(f"{'':16}" + "".join(f"{r:>18}" for r in table))
        for m in METHODS:
            cells = []
            for r in table:
                cell = table[r][m]
                std = "-" if cell["std"] is None else f"{cell['std']:.2f}"
                cells.append("-" if cell["mean"] is None else f"{cell['mean']:.2f} ({std})")
            print(f"{m:16}" + "".join(f"{c:>18}" for c in cells))
        for path in figures:
            print(f"figure: {path}")
    sys.stderr.write(f"{len(samples)} samples in {time.monotonic() - start:.1f} s\n")
    return _fail("experiment linear-unit", figures_failed) if figures_failed else 0


def cmd_bench(args: argparse.Namespace) -> int:
    from headd import bench

    result = bench.BENCHES[args.what](args)
    print(json.dumps(result, indent=2))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="headd", description="Driver and controller daemon "
                                     "for an active stereo head (TRC BiSight/UniSight).")
    parser.add_argument("--version", action="version", version=f"headd {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("probe", help="open the motion controller, print its identification "
                       "and the state of all axes as JSON")
    p.add_argument("--config", help="config file (default: the built-in simulator)")
    p.set_defaults(func=cmd_probe)

    p = sub.add_parser("sim", help="serve the simulated controller on a pseudo-terminal "
                       "(--modbus: the simulated drives on Modbus TCP and RTU)",
                       epilog=_sim_epilog(), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", help="config file whose head model is simulated")
    p.add_argument("--baudrate", type=int, help="emulated line speed (default: the config's)")
    p.add_argument("--link", help="also make this path a symlink to the pty (stable across "
                   "simulated reconnects)")
    p.add_argument("--modbus", action="store_true",
                   help="serve AZ-map Modbus drives (device ids = the axes' motors) on "
                   "127.0.0.1 TCP and on a pty (RTU) instead of the PMAC dialect")
    p.add_argument("--modbus-port", type=int, default=0, metavar="PORT",
                   help="Modbus TCP port (default: any free one; printed)")
    p.add_argument("--no-line-emulation", action="store_true",
                   help="answer at once instead of at the line's speed")
    p.set_defaults(func=cmd_sim)

    p = sub.add_parser("config", help="check, show or document a configuration")
    csub = p.add_subparsers(dest="config_command", required=True, metavar="ACTION")
    c = csub.add_parser("check", help="validate a config file")
    c.add_argument("file")
    c.set_defaults(func=cmd_config_check)
    c = csub.add_parser("show", help="print the effective configuration as TOML")
    c.add_argument("--config", help="config file (default: the built-in default)")
    c.set_defaults(func=cmd_config_show)
    c = csub.add_parser("doc", help="print the reference of every key (type, default, "
                        "allowed values, meaning) as Markdown: docs/config.md")
    c.set_defaults(func=cmd_config_doc)
    c = csub.add_parser("router-acl", help="print, as JSON, the access_control block of a "
                        "Zenoh router that connects to this daemon as one of zenoh.routers, "
                        "for the router's own config")
    c.add_argument("--config", required=True, help="the daemon's config file")
    c.set_defaults(func=cmd_config_router_acl)

    p = sub.add_parser("vision", help="write PNGs of what the disparity measurement sees, "
                       "level by level")
    p.add_argument("left", nargs="?", help="left image (any format OpenCV reads; grey)")
    p.add_argument("right", nargs="?", help="right image")
    p.add_argument("--out", required=True, help="directory for the PNGs")
    p.add_argument("--levels", type=int, help="pyramid levels (default: down to ~16x15)")
    p.add_argument("--synthetic", type=float, metavar="DISPARITY",
                   help="instead of images, a textured plane at this disparity [px]")
    p.set_defaults(func=cmd_vision)

    p = sub.add_parser("run", help="the daemon: drive the head, explore, serve Zenoh",
                       description="The daemon: open the bus, the motion controller and the "
                       "cameras, home the head, explore, and serve commands over Zenoh.",
                       epilog="Signals: SIGTERM, SIGINT, SIGHUP, SIGQUIT, SIGXCPU and SIGPWR "
                       "stop the axes and shut down cleanly (exit 0); SIGUSR1, SIGUSR2, "
                       "SIGALRM, SIGVTALRM, SIGPROF, SIGIO, SIGSTKFLT, SIGXFSZ and the "
                       "real-time signals are logged and ignored; SIGPIPE is ignored (a "
                       "write to a closed pipe fails instead).")
    p.add_argument("--config", help="config file (default: the built-in simulator)")
    p.add_argument("--once", action="store_true",
                   help="explore once, print the depth table and exit")
    p.set_defaults(func=cmd_run)

    def client_options(p: argparse.ArgumentParser, timeout: float = 10.0) -> None:
        p.add_argument("--connect", default=ZenohSection().listen[0], metavar="ENDPOINT",
                       help="the daemon's (or a router's) Zenoh endpoint")
        p.add_argument("--head", default=HeadSection().name, help="the head's name (head.name)")
        p.add_argument("--timeout", type=float, default=timeout, help="reply timeout [s]")
        p.add_argument("--user", help="log in to Zenoh as this user (zenoh.users_file)")
        p.add_argument("--password-file", metavar="FILE", help="the user's password")

    for name, text in (("status", "the daemon's state as JSON"), ("stop", "stop all motion"),
                       ("home", "home all axes")):
        p = sub.add_parser(name, help=text)
        client_options(p, 60.0 if name == "home" else 10.0)
        p.set_defaults(func=cmd_call)
    p = sub.add_parser("fixate", help="fixate a direction and print the depth measured")
    p.add_argument("azimuth_deg", type=_finite)
    p.add_argument("elevation_deg", type=_finite)
    client_options(p, 30.0)
    p.set_defaults(func=cmd_call)
    p = sub.add_parser("watch", help="print what the daemon publishes, a line a sample")
    p.add_argument("keyexpr", nargs="?", help="default: headd/<head>/**")
    p.add_argument("--json", action="store_true")
    p.add_argument("--count", type=int, help="stop after this many samples")
    p.add_argument("--seconds", type=float, help="stop after this long")
    client_options(p)
    p.set_defaults(func=cmd_watch)

    p = sub.add_parser("explore", help="explore with gaze and vergence and print the depth "
                       "table (Hansen & Sommer §5): in-process with --scene, else on the daemon")
    p.add_argument("--scene", choices=settings_of(CamerasSection)["scene"].choices,
                   help="run the in-process simulator on this scene")
    client_options(p)
    p.add_argument("--seconds", type=float, default=600.0, help="client: longest wait")
    p.add_argument("--azimuth", type=_range, default=DaemonSection().azimuth, metavar="A:B")
    p.add_argument("--elevation", type=_range, default=DaemonSection().elevation,
                   metavar="C:D")
    p.add_argument("--preset", choices=("fast", "paper"), default="fast",
                   help="vergence gains: ours (Kp=1) or the paper's (Kp=0.3, Kd=0.05)")
    p.add_argument("--distance", type=float, default=2000.0, help="plane scene: distance [mm]")
    p.add_argument("--seed", type=int, default=0, help="scene textures")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--plot", default="explore.png",
                   help="polar depth plot (Fig. 12) PNG, or 'none'")
    p.set_defaults(func=cmd_explore)

    p = sub.add_parser("experiment", help="reproduce an experiment of the papers")
    esub = p.add_subparsers(dest="experiment", required=True, metavar="NAME")
    e = esub.add_parser("step-response", help="Fig. 8 in the closed simulated loop")
    e.add_argument("--distance", type=float, default=2000.0, help="of the plane [mm]")
    e.add_argument("--offset", type=float, default=100.0, help="starting disparity [px]")
    e.add_argument("--cycles", type=int, default=30)
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--json", action="store_true")
    e.add_argument("--plot", default="step-response.png", help="curves PNG, or 'none'")
    e.set_defaults(func=cmd_experiment)
    e = esub.add_parser("error-model", help="Interaction Range Table II: the cues' theoretical "
                        "errors")
    e.add_argument("--config", help="config whose head model gives the parameters")
    e.add_argument("--model", choices=settings_of(HeadSection)["model"].choices,
                   help="a head preset instead of the config's model (seed001: the older name "
                   "of humanoid)")
    e.add_argument("--object-width", type=float, default=90.0,
                   help="W [mm] (Interaction Range: 90)")
    e.add_argument("--json", action="store_true")
    e.set_defaults(func=cmd_error_model)
    e = esub.add_parser("linear-unit", help="Interaction Range Table I: the cues and their fusion on "
                        "ten objects at random distances")
    e.add_argument("--seed", type=int, default=0, help="positions, objects and textures")
    e.add_argument("--positions", type=_positive_int, default=100, help="per object")
    e.add_argument("--objects", type=_positive_int, default=10, choices=range(1, 11),
                   metavar="1..10", help="how many of the ten objects")
    e.add_argument("--workers", type=_positive_int, default=None,
                   help="processes (default: one per core)")
    e.add_argument("--plot-dir", default=".", help="where the PNGs go, or 'none'")
    e.add_argument("--json", action="store_true", help="Table I as JSON")
    e.add_argument("--quiet", action="store_true", help="no progress bar")
    e.set_defaults(func=cmd_linear_unit)

    p = sub.add_parser("bench", help="measure performance; prints JSON")
    bsub = p.add_subparsers(dest="what", required=True, metavar="WHAT")
    b = bsub.add_parser("serial", help="full state reads per second over the simulated line")
    b.add_argument("--seconds", type=float, default=3.0, help="measuring time per baud rate")
    b.add_argument("--baud", type=int, nargs="+", default=[38400, 115200])
    b.set_defaults(func=cmd_bench)
    b = bsub.add_parser("bus", help="depth-point and state latency to another process, "
                        "and the state rate sustained")
    b.add_argument("--points", type=int, default=500)
    b.add_argument("--seconds", type=float, default=2.0)
    b.set_defaults(func=cmd_bench)
    b = bsub.add_parser("loop", help="vergence loop cycles per second in fixations of the "
                        "simulated lab, rendering excluded and included")
    b.add_argument("--cycles", type=_positive_int, default=300,
                   help="at least this many cycles, in whole fixations")
    b.set_defaults(func=cmd_bench)
    b = bsub.add_parser("soak", help="the daemon against the misbehaving simulator (err, "
                        "beyond, stale, silent, disconnect, reset in turn) while commands, a "
                        "viewer's commands, oversized payloads and ignored signals arrive: "
                        "recoveries, limits, exceptions, memory")
    b.add_argument("--minutes", type=float, default=10.0)
    b.add_argument("--drop-rate", type=float, default=0.02, help="replies dropped")
    b.add_argument("--corrupt-rate", type=float, default=0.01,
                   help="replies with a corrupted byte")
    b.add_argument("--seed", type=int, default=0)
    b.set_defaults(func=cmd_bench)
    b = bsub.add_parser("flood", help="headd run on the simulator flooded with oversized "
                        "commands from many sessions: its memory over time, and whether it "
                        "still answers")
    b.add_argument("--clients", type=int, default=20, help="attacking Zenoh sessions")
    b.add_argument("--queries", type=int, default=5, help="queries per session and round")
    b.add_argument("--mb", type=float, default=10.0, help="payload of each query [MB]")
    b.add_argument("--rounds", type=int, default=1, help="times the attack is repeated")
    b.add_argument("--timeout", type=float, default=5.0, help="each query's timeout [s]")
    b.add_argument("--settle-seconds", type=float, default=3.0,
                   help="wait between start-up and the baseline")
    b.add_argument("--idle-seconds", type=float, default=30.0,
                   help="idle time after the attack before the last reading")
    b.set_defaults(func=cmd_bench)
    b = bsub.add_parser("vision", help="disparity speed per 512x480 pair, beside OpenCV "
                        "StereoBM and StereoSGBM")
    b.add_argument("--repeats", type=int, default=50)
    b.add_argument("--disparity", type=float, default=12.3, help="of the test pair [px]")
    b.add_argument("--seed", type=int, default=0)
    b.set_defaults(func=cmd_bench)
    return parser


_RANGE = re.compile(r"^-?\d+(\.\d*)?:-?\d+(\.\d*)?$")


def _join_ranges(argv: Sequence[str]) -> list[str]:
    """``--azimuth -55:50`` as ``--azimuth=-55:50``: argparse would take the leading minus
    for an option."""
    out: list[str] = []
    for arg in argv:
        if out and out[-1] in ("--azimuth", "--elevation") and _RANGE.match(arg):
            out[-1] = f"{out[-1]}={arg}"
        else:
            out.append(arg)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(_join_ranges(sys.argv[1:] if argv is None else argv))
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    if not args.verbose:
        # pymodbus logs every unanswered request as an error; the driver raises it as one,
        # and the command says it in one line.
        logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
    name = {"config": f"config {getattr(args, 'config_command', '')}",
            "experiment": f"experiment {getattr(args, 'experiment', '')}"}.get(args.command,
                                                                              args.command)
    func: Callable[[argparse.Namespace], int] = args.func
    if sys.stdout is not None and not isinstance(sys.stdout, _Output):   # None: fd 1 closed
        sys.stdout = _Output(sys.stdout)
    try:
        code = func(args)
        if sys.stdout is not None:
            sys.stdout.flush()       # a full disk or a gone reader shows now, not at exit
        return code
    except OutputError as err:       # e.g. `headd watch | head`: the reader has gone
        return _output_failed(name, err)
    except ConfigError as err:
        return _fail(name, str(err), EXIT_CONFIG)
    except HeadError as err:
        return _fail(name, str(err))
    except KeyboardInterrupt:
        return 130
    except Exception as err:
        from headd.bus import BusError
        from headd.bus.messages import CommandError
        from headd.pictures import ImageWriteError
        if isinstance(err, (BusError, CommandError, ImageWriteError)):
            text = str(err).splitlines()[0]
            return _fail(name, text.removeprefix(f"{name}: "))
        raise
