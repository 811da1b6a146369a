"""``headd sim``, the simulated controller (or drives) for any client, with fault commands
on stdin; and ``headd probe``, which opens a motion controller and reads it (and, with
``--cameras``, the cameras)."""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
from typing import Any

from headd.cli.options import unit_option, with_unit
from headd.config import ConfigError, load_config


def cmd_probe(args: argparse.Namespace) -> int:
    from headd.assembly import assemble
    from headd.skew import pair_report

    config = load_config(args.config)
    head = assemble(config, calibrated=False)
    try:
        info = head.motion.open()
        states = head.motion.read_state()
        out: dict[str, Any] = {"controller": info.to_json(),
                               "axes": {name: s.to_json() for name, s in states.items()}}
        if args.cameras:
            # The cameras opened and one pair grabbed: its skew, and the controls each
            # camera kept (``status``'s "cameras"); None without cameras.
            out["cameras"] = None
            if head.cameras is not None:
                with head.cameras:
                    head.cameras.grab()
                    out["cameras"] = pair_report(head.cameras)
    finally:
        head.motion.close()
    print(json.dumps(out, indent=2))
    return 0


def _server(args: argparse.Namespace, config: Any, baudrate: int) -> Any:
    """The simulated head behind its protocol server, not yet started."""
    from headd.drivers.clock import WALL_CLOCK
    from headd.sim.mechanics import SimHead

    head = SimHead(config.model, WALL_CLOCK, unit=config.sim.unit)
    emulate_line = not args.no_line_emulation
    if args.modbus and args.dialect:
        raise ConfigError("--dialect is the TRC controller's dialect; --modbus serves the AZ "
                          "drives' register map, which has none", key="--dialect")
    if args.modbus:
        from headd.sim.modbus_server import ModbusServer

        return ModbusServer(head, tcp_port=args.modbus_port, baudrate=baudrate,
                            emulate_line=emulate_line, link_path=args.link)
    from headd.backends import motion_dialect
    from headd.config.files import read_dialect
    from headd.sim.pmac_server import PmacServer

    dialect = (read_dialect(args.dialect, "--dialect") if args.dialect
               else motion_dialect(config))
    return PmacServer(head, baudrate=baudrate, emulate_line=emulate_line, link_path=args.link,
                      dialect=dialect)


def cmd_sim(args: argparse.Namespace) -> int:
    config = with_unit(load_config(args.config), args.unit)
    if args.what == "truth":
        return cmd_sim_truth(config)
    baudrate = args.baudrate or config.motion.baudrate
    server = _server(args, config, baudrate)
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
                    "motors": {str(a.motor): a.name for a in config.model.axes.values()},
                    "dialect": server.dialect.source}
        print(json.dumps({**info, "head_model": config.model.name, "unit": config.sim.unit}),
              flush=True)
        threading.Thread(target=_serve_fault_commands, args=(server,), name="sim-faults",
                         daemon=True).start()
        done.wait()
    finally:
        server.stop()
    return 0


def unit_truth(model: Any, unit: int, fps: float) -> dict[str, Any]:
    """What ``headd sim truth`` prints: simulated unit ``unit`` of ``model`` as built. The
    one way out of the simulator for a unit's truth (tests and benches score by it)."""
    from headd.sim.truth import truth_json
    from headd.sim.unit import draw_unit

    return truth_json(draw_unit(unit, model), model, fps)


def cmd_sim_truth(config: Any) -> int:
    print(json.dumps(unit_truth(config.model, config.sim.unit, config.cameras.fps), indent=2))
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
    from headd.sim.faults import IN_PROCESS_COMMANDS, MODBUS_COMMANDS, usage

    return ("While it runs, it reads fault commands on stdin, one a line, and answers each\n"
            "with one JSON line on stdout ({\"ok\": true, \"fault\": \"err 3\", ...} or\n"
            "{\"ok\": false, \"error\": \"...\"}); the end of stdin does not stop it:\n"
            f"{usage()}\n"
            f"With --modbus only {', '.join(MODBUS_COMMANDS)} apply (a pulled cable: no bytes\n"
            "on the RTU pty, exception 11 on TCP); the others are refused. headd run on\n"
            f"the in-process simulator takes {', '.join(IN_PROCESS_COMMANDS)} on the\n"
            "Unix socket its [sim] faults names.")


def add_commands(sub: Any) -> None:
    p = sub.add_parser("probe", help="open the motion controller, print its identification "
                       "and the state of all axes as JSON (--cameras: and the cameras' "
                       "controls and a pair's skew)")
    p.add_argument("--config", help="config file (default: the built-in simulator)")
    p.add_argument("--cameras", action="store_true", help="also open the cameras, grab one "
                   "pair and print what each camera kept of the controls asked and the "
                   "pair's skew (as status shows them)")
    p.set_defaults(func=cmd_probe)

    p = sub.add_parser("sim", help="serve the simulated controller on a pseudo-terminal "
                       "(--modbus: the simulated drives on Modbus TCP and RTU)",
                       epilog=_sim_epilog(), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("what", nargs="?", choices=("truth",), metavar="truth",
                   help="instead of serving, print the simulated unit's truth as JSON: each "
                   "camera's fx, fy, cx, cy, dist [k1, k2, p1, p2, k3], mounting, photometry "
                   "and noise; zero_offsets_deg (per axis, the encoder reading at which it "
                   "is truly at its zero) and optical_zero_offsets_deg (a vergence's where its "
                   "optical axis is square to the tilt axis); baseline_mm and "
                   "optical_baseline_mm; exposure and latency")
    p.add_argument("--config", help="config file whose head model is simulated")
    unit_option(p, default=None)
    p.add_argument("--baudrate", type=int, help="emulated line speed (default: the config's)")
    p.add_argument("--link", help="also make this path a symlink to the pty (stable across "
                   "simulated reconnects)")
    p.add_argument("--dialect", metavar="FILE",
                   help="speak the TRC dialect of this file (docs/dialect.md) instead of the "
                   "config's motion.dialect (default: the built-in PMAC dialect)")
    p.add_argument("--modbus", action="store_true",
                   help="serve AZ-map Modbus drives (device ids = the axes' motors) on "
                   "127.0.0.1 TCP and on a pty (RTU) instead of the PMAC dialect")
    p.add_argument("--modbus-port", type=int, default=0, metavar="PORT",
                   help="Modbus TCP port (default: any free one; printed)")
    p.add_argument("--no-line-emulation", action="store_true",
                   help="answer at once instead of at the line's speed")
    p.set_defaults(func=cmd_sim)
