"""Fault commands for the simulators, one a line: what ``headd sim`` reads on its standard
input, what the in-process simulator of ``headd run`` reads on its ``[sim] faults``
socket (:mod:`headd.sim.fault_socket`), and what tests and benches send in-process.

:func:`parse_fault_command` reads one line; the server acts on it
(``PmacServer.apply_fault``, ``ModbusServer.apply_fault``,
``SimController.apply_fault``); :func:`answer_fault_line`
does both and gives the one JSON-able answer of the line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:    # `headd sim --help` lists the faults without loading the simulator
    from headd.sim.mechanics import SimHead

# name -> (its argument, or "", and what it does). The one list: the parser, the
# servers and ``headd sim --help`` all read it.
COMMANDS: dict[str, tuple[str, str]] = {
    "err": ("CODE", "refuse every line with BEL ERRnnn CR, doing nothing"),
    "beyond": ("", "report impossible positions (999999 counts)"),
    "stale": ("", "answer each line with the previous line's reply"),
    "drop": ("P", "drop that fraction of the replies (0..1)"),
    "corrupt": ("P", "garble one byte of that fraction of the replies"),
    "silent": ("", "answer nothing (the commands still act)"),
    "disconnect": ("SECONDS", "pull the cable that long, then plug it back in"),
    "reset": ("", "reset the controller: motion stops, homing is lost"),
    "none": ("", "back to normal: every fault cleared, cable in"),
    "status": ("", "report: faults in force, last lines received, axes"),
}
# What the Modbus drives simulate: a pulled cable (RTU: no bytes either way; TCP: the
# gateway answers exception 11), a reset of every drive, and the way back.
MODBUS_COMMANDS = ("disconnect", "reset", "none", "status")
# What the in-process simulator (motion.backend = "sim", through [sim] faults) simulates:
# it has no line to refuse or garble, only a cable to pull and a controller to reset.
IN_PROCESS_COMMANDS = ("disconnect", "reset", "none", "status")
LONGEST_DISCONNECT_S = 3600.0
_EXAMPLE = {"CODE": "13", "P": "0.1", "SECONDS": "2"}


class FaultCommandError(ValueError):
    """A line that is no fault command, or one this server does not simulate."""


@dataclass(frozen=True)
class FaultCommand:
    name: str
    value: float | None = None

    def __str__(self) -> str:
        if self.value is None:
            return self.name
        return f"{self.name} {self.value:g}"


class FaultServer(Protocol):
    def apply_fault(self, command: FaultCommand) -> dict[str, Any]: ...


def usage(names: tuple[str, ...] | None = None) -> str:
    """The commands, one a line (for ``--help`` and error messages)."""
    rows = [(f"{n} {COMMANDS[n][0]}".strip(), COMMANDS[n][1]) for n in (names or COMMANDS)]
    width = max(len(r[0]) for r in rows)
    return "\n".join(f"  {cmd:<{width}}  {what}" for cmd, what in rows)


def parse_fault_command(line: str) -> FaultCommand | None:
    """One line as a command; None for a blank line. Raises FaultCommandError naming what
    is wrong."""
    words = line.split()
    if not words:
        return None
    name, args = words[0].lower(), words[1:]
    if name not in COMMANDS:
        raise FaultCommandError(f"unknown fault command {words[0]!r}; the commands are "
                                f"{', '.join(COMMANDS)}")
    argument = COMMANDS[name][0]
    if not argument:
        if args:
            raise FaultCommandError(f"{name} takes no argument, got {' '.join(args)!r}")
        return FaultCommand(name)
    if len(args) != 1:
        raise FaultCommandError(f"{name} takes one argument, {argument} "
                                f"(e.g. {name} {_EXAMPLE[argument]})")
    return FaultCommand(name, _argument(name, argument, args[0]))


def refuse_unsimulated(command: FaultCommand, simulated: tuple[str, ...], by: str,
                       because: str, where: str) -> None:
    """Raise FaultCommandError unless ``command`` is one of ``simulated``: the error names
    the command, who does not simulate it (``by``), why, and the commands ``where``."""
    if command.name in simulated:
        return
    others = ", ".join(f"{n} {COMMANDS[n][0]}".strip() for n in simulated)
    raise FaultCommandError(f"{command.name} is not simulated by {by} ({because}); "
                            f"{where} the commands are {others}")


def _argument(name: str, kind: str, text: str) -> float:
    if kind == "CODE":
        digits = text.upper().removeprefix("ERR")
        if not (digits.isdigit() and 1 <= int(digits) <= 999):
            raise FaultCommandError(f"{name} {text}: CODE is the controller's error code, "
                                    "a whole number 1..999")
        return float(int(digits))
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if kind == "P" and not 0.0 <= value <= 1.0:
        raise FaultCommandError(f"{name} {text}: P is a fraction of the replies, in [0, 1]")
    if kind == "SECONDS" and not 0.0 < value <= LONGEST_DISCONNECT_S:
        raise FaultCommandError(f"{name} {text}: SECONDS is how long the cable stays out, "
                                f"in (0, {LONGEST_DISCONNECT_S:g}]")
    return value


def answer_fault_line(server: FaultServer, line: str) -> dict[str, Any] | None:
    """Parse ``line`` and act on it: ``{"ok": true, "fault": "err 3", ...}``, or
    ``{"ok": false, "error": "..."}`` for a bad line. None for a blank line."""
    try:
        command = parse_fault_command(line)
        if command is None:
            return None
        return {"ok": True, "fault": str(command), **server.apply_fault(command)}
    except FaultCommandError as err:
        return {"ok": False, "error": str(err)}


def axes_report(head: SimHead) -> dict[str, dict[str, Any]]:
    """What the simulated axes really do (true angles, not what a controller reports)."""
    with head.lock:
        head.update()
        return {name: {"deg": round(a.actual / a.spec.counts_per_deg, 4),
                       "moving": a.moving, "homing": a.homing, "homed": a.homed,
                       "enabled": a.amp_enabled and not a.open_loop}
                for name, a in head.by_name.items()}
