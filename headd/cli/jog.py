"""``headd jog``: move the head by hand from a terminal (curses), the state live on screen.

The keys and their steps, the daemon's state and its loss are :mod:`headd.jog`'s; this is
the screen, the keys' table and the ways the command ends. From the time the screen is up,
every end — ``q``, Ctrl-C, SIGTERM, SIGHUP, an exception, the daemon lost — sends a stop,
and curses gives the terminal back as it was.
"""

from __future__ import annotations

import argparse
import curses
import signal
import sys
from collections.abc import Callable
from typing import Any

from headd.cli.options import client_of, client_options, finite
from headd.cli.output import fail
from headd.cli.signals import Interrupted, stopping_on_signals
from headd.config import ConfigError, load_config
from headd.jog import (
    CALL_TIMEOUT_S,
    PAN,
    STEPS_DEG,
    TILT,
    VERGENCE,
    JogSession,
    lost_after_s,
)

TICK_MS = 50                    # the screen and the pending steps, this often
# Under the first line, the stop and quit keys first: on screen in any terminal of at
# least 2 rows and 21 columns (an 80x24 one cut the old line's end, its stop key).
HELP = ("space: stop   q: quit   h: home   arrows: pan (left/right), tilt (up/down)   "
        "[ ]: vergence out/in   + -: step")


def key_actions(session: JogSession) -> dict[int, Callable[[], None]]:
    """Each key's action. Pan is positive to the right, tilt up, vergence inward."""
    actions: dict[int, Callable[[], None]] = {
        curses.KEY_LEFT: lambda: session.jog(PAN, -1),
        curses.KEY_RIGHT: lambda: session.jog(PAN, +1),
        curses.KEY_UP: lambda: session.jog(TILT, +1),
        curses.KEY_DOWN: lambda: session.jog(TILT, -1),
        ord("["): lambda: session.jog(VERGENCE, -1),
        ord("]"): lambda: session.jog(VERGENCE, +1),
        ord("h"): session.home,
        ord(" "): session.stop,
    }
    for key in "+=":
        actions[ord(key)] = lambda: session.change_step(finer=False)
    for key in "-_":
        actions[ord(key)] = lambda: session.change_step(finer=True)
    return actions


STOP, QUIT = ord(" "), ord("q")     # acted on before the keys typed ahead


def read_keys(window: Any) -> list[int]:
    """The next key (waiting up to a tick for it) and every key typed after it, at once."""
    first = window.getch()
    if first == -1:
        return []
    keys = [first]
    window.nodelay(True)
    try:
        while (key := window.getch()) != -1:
            keys.append(key)
    finally:
        window.timeout(TICK_MS)
    return keys


def in_turn(keys: list[int]) -> list[int]:
    """The keys to act on: a quit among them, alone (its way out sends the stop), else
    from the last stop among them on. A stop is not queued behind the steps typed before
    it (each of which could send a move first), and a quit is not lost to a stop after it."""
    if QUIT in keys:
        return [QUIT]
    last = max((i for i, key in enumerate(keys) if key == STOP), default=0)
    return keys[last:]


def _yes(flag: Any) -> str:
    return "yes" if flag else "no"


def screen_lines(session: JogSession, where: str) -> list[str]:
    """What the screen shows, line by line."""
    state = session.snapshot()
    fault = state.get("fault")
    lines = [f"headd jog: head {session.client.head!r} at {where}   mode: "
             f"{state.get('mode', '?')}" + (f"   FAULT: {fault.get('reason')}" if fault else ""),
             HELP,
             "",
             f"{'axis':<16}{'position':>10}{'target':>10}   {'soft limits':<16}"
             f"{'in position':<13}{'homed':<7}fault"]
    for name in session.axes:
        axis = state.get("axes", {}).get(name, {})
        lo, hi = session.limits.get(name, (float("nan"), float("nan")))
        target = session.targets.get(name)
        fault_text = axis.get("fault_reason") or ("yes" if axis.get("fault") else "-")
        position = axis.get("position_deg")
        lines.append(f"{name:<16}{'?' if position is None else f'{position:.3f}':>10}"
                     f"{'-' if target is None else f'{target:.3f}':>10}   "
                     f"{f'[{lo:g}, {hi:g}]':<16}{_yes(axis.get('in_position')):<13}"
                     f"{_yes(axis.get('homed')):<7}{fault_text}")
    pending = ", ".join(f"{n} {v:+g}" for n, v in session.pending.items()) or "-"
    lines += ["",
              f"step: {session.step_deg:g} deg ({STEPS_DEG[0]:g}-{STEPS_DEG[-1]:g})   "
              f"speed: {100 if session.speed is None else 100 * session.speed:g} %   "
              f"pending: {pending}",
              f"last: {session.message}"]
    if session.lost:
        lines += ["", f"LOST THE DAEMON: {session.lost}; stopping and quitting"]
    return lines


def draw(window: Any, lines: list[str]) -> None:
    """``lines`` on ``window``, each cut to its width (a small terminal shows less)."""
    rows, cols = window.getmaxyx()
    window.erase()
    for row, text in enumerate(lines[:rows]):
        try:
            window.addnstr(row, 0, text, max(cols - 1, 0))
        except curses.error:         # the last cell of a tiny window
            pass
    window.refresh()


def run_screen(window: Any, session: JogSession, where: str) -> bool:
    """The screen until ``q`` (True) or the daemon is lost (False); a stop is sent on
    every way out."""
    try:
        curses.curs_set(0)
    except curses.error:             # a terminal that cannot hide its cursor
        pass
    window.timeout(TICK_MS)
    actions = key_actions(session)
    stopped = False
    try:
        while True:
            if session.check_lost():
                draw(window, screen_lines(session, where))
                session.stop(timeout_s=1.0)
                stopped = True
                return False
            draw(window, screen_lines(session, where))
            for key in in_turn(read_keys(window)):
                if key == QUIT:
                    return True
                action = actions.get(key)
                if action is not None:
                    action()
            session.tick()
    finally:
        if not stopped:
            session.stop(timeout_s=1.0)


def cmd_jog(args: argparse.Namespace) -> int:
    if args.speed is not None and not 0.0 < args.speed <= 1.0:
        raise ConfigError(f"--speed {args.speed:g} must be in (0, 1], a fraction of each "
                          "axis's configured speed")
    if not sys.stdin.isatty() or not sys.stdout.isatty():
        return fail("jog", "needs a terminal (its standard input and output)")
    config = load_config(args.client_config)
    client = client_of(args, config=config)
    session = JogSession(client, step_deg=args.step, speed=args.speed,
                         lost_after=lost_after_s(config.daemon.state_rate_hz),
                         call_timeout_s=args.timeout)
    # A suspended jog could not stop the head (nor see the daemon go): Ctrl-Z does nothing.
    suspend = signal.signal(signal.SIGTSTP, signal.SIG_IGN)
    try:
        # Ctrl-C, SIGTERM, SIGHUP: end as a quit does (the stop sent, the terminal given
        # back), then exit 128 + the signal.
        with stopping_on_signals():
            session.start()
            quit_ = curses.wrapper(run_screen, session, client.endpoint)
    except Interrupted:
        print(f"headd jog: {session.message}", file=sys.stderr)
        raise
    finally:
        signal.signal(signal.SIGTSTP, suspend)
        session.close()
        client.close()
    if not quit_:
        return fail("jog", f"lost the daemon {client.head!r} at {client.endpoint}: "
                    f"{session.lost}; the stop it sent: {session.message}")
    print(f"headd jog: {session.message}", file=sys.stderr)
    return 0


def add_commands(sub: Any) -> None:
    p = sub.add_parser("jog", help="move the head by hand from a terminal: arrows pan and "
                       "tilt, [ ] vergence, h home, space stop, q quit",
                       description="A terminal UI on a running daemon: each key is a step of "
                       "an axis (a relative move, within its soft limits); the state live on "
                       "screen. It stops the axes whenever it ends, and ends (exit 1) when it "
                       "loses the daemon: its liveliness token goes, or no state comes for "
                       "5 state periods (at least 1 s).")
    client_options(p, CALL_TIMEOUT_S, from_config=True)
    p.add_argument("--step", type=finite, default=1.0, metavar="DEG",
                   help=f"the first step, in deg (the nearest of "
                   f"{', '.join(f'{s:g}' for s in STEPS_DEG)}; + and - change it)")
    p.add_argument("--speed", type=finite, help="a fraction (0-1] of each axis's speed "
                   "(default: the configured speed)")
    p.set_defaults(func=cmd_jog)
