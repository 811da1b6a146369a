"""What the daemon is doing: its mode, as published (``state``, ``status``) and in STATUS=."""

from __future__ import annotations

from enum import StrEnum


class Mode(StrEnum):
    """The daemon's mode; its value is the text the bus and systemd see."""

    STARTING = "starting"        # opening the bus, the controller and the cameras
    HOMING = "homing"            # at start, a home job, or re-homing after a fault
    IDLE = "idle"
    EXPLORING = "exploring"
    FIXATING = "fixating"
    MOVING = "moving"            # a move command's axes under way
    FAULT = "fault"              # recovering from a fault
    STOPPING = "stopping"
    STOPPED = "stopped"


JOB_MODES = {"explore": Mode.EXPLORING, "fixate": Mode.FIXATING, "home": Mode.HOMING,
             "move": Mode.MOVING}
"""The mode while a job of each kind runs."""
