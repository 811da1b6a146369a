"""From a validated config to an (unopened) driver, through the registry by name."""

from __future__ import annotations

from drivers.clock import WALL_CLOCK, Clock
from drivers.interface import MotionController
from drivers.registry import open_motion
from headd.config import Config


def make_motion(config: Config, clock: Clock = WALL_CLOCK) -> MotionController:
    m = config.motion
    options = {"sim": {}, "trc": {"port": m.port, "baudrate": m.baudrate,
                                  "timeout_s": m.timeout_s, "retries": m.retries}}[m.backend]
    return open_motion(m.backend, config.model, clock=clock, **options)
