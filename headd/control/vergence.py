"""Vergence control (Hansen & Sommer §4, §5.3b): the right camera fixates, the left one verges.

The error is the centre disparity Dc at the current pyramid level (full-size pixels),
turned into the angle the left camera is off by: atan(Dc / f). The PD law of eq. 8
gives the offset added to the left vergence angle each cycle:
    d_alpha_l = Kp * e + Kd * (e - e_previous).
The paper's preset is Kp = 0.3, Kd = 0.05 (tuned in its simulation); since Dc measures
the angle error directly, a gain of one removes it in one step (``FAST``), damped by
the measurement's own error. Control starts at the coarsest level after a saccade and
goes one level finer when |Dc| is below half the largest disparity the next finer
level can measure (a level sees +-lambda/2 = +-3 of its pixels, i.e. 3 * 2^l px). It
converges at the finest level, or at the finest one that sees the centre when the loop
says the finer ones do not (:meth:`VergenceController.converge_at`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

MEASURABLE_LEVEL_PX = 3.0          # +-lambda/2 at the level's own resolution


@dataclass(frozen=True)
class VergenceGains:
    name: str
    kp: float
    kd: float


PAPER = VergenceGains("paper", kp=0.3, kd=0.05)
FAST = VergenceGains("fast", kp=1.0, kd=0.0)
GAIN_PRESETS = {PAPER.name: PAPER, FAST.name: FAST}


def measurable_px(level: int) -> float:
    """The largest disparity (full-size pixels) level ``level`` measures."""
    return MEASURABLE_LEVEL_PX * 2 ** level


@dataclass(frozen=True)
class VergenceStep:
    level: int                  # the level Dc was measured at
    dc_px: float | None
    error_deg: float | None
    delta_deg: float            # to add to the left vergence angle
    next_level: int
    converged: bool


class VergenceController:
    """One fixation's vergence loop. Feed it Dc each cycle; it says how far to turn the
    left camera, at which level to measure next, and when the fixation has converged
    (at the finest level, |Dc| under ``converge_px`` for ``converge_cycles`` cycles; at
    a coarser one once :meth:`converge_at` says the finer ones do not see the centre)."""

    def __init__(self, gains: VergenceGains, focal_px: float, *, coarsest_level: int,
                 finest_level: int = 0, converge_px: float = 0.25,
                 converge_cycles: int = 2) -> None:
        if focal_px <= 0:
            raise ValueError(f"focal length {focal_px} px is not positive")
        if not 0 <= finest_level <= coarsest_level:
            raise ValueError(f"levels {finest_level}..{coarsest_level} are not in order")
        self.gains = gains
        self.focal_px = focal_px
        self.coarsest_level = coarsest_level
        self.finest_level = finest_level
        self.converge_px = converge_px
        self.converge_cycles = converge_cycles
        self.reset()

    def reset(self, start_level: int | None = None) -> None:
        """After a saccade: back to the coarsest level (or ``start_level``, when the
        disparity is already known to be small), no derivative history."""
        if start_level is not None and not self.finest_level <= start_level <= self.coarsest_level:
            raise ValueError(f"start level {start_level} outside {self.finest_level}.."
                             f"{self.coarsest_level}")
        self.level = self.coarsest_level if start_level is None else start_level
        self.converging_level = self.finest_level     # where this fixation converges
        self._previous_error: float | None = None
        self._calm_cycles = 0
        self.cycles = 0

    def converge_at(self, level: int) -> None:
        """The centre is seen at ``level`` and not at the levels finer than it (a texture
        of coarse scale only, or a flat patch): this fixation converges there."""
        if not self.finest_level <= level <= self.coarsest_level:
            raise ValueError(f"level {level} outside {self.finest_level}..{self.coarsest_level}")
        self.converging_level = max(self.converging_level, level)

    def error_deg(self, dc_px: float) -> float:
        return math.degrees(math.atan2(dc_px, self.focal_px))

    def step(self, dc_px: float | None, level: int | None = None) -> VergenceStep:
        """One cycle: Dc as measured at ``level`` (default: the level asked for)."""
        self.cycles += 1
        if level is not None:
            if not self.finest_level <= level <= self.coarsest_level:
                raise ValueError(f"level {level} outside {self.finest_level}.."
                                 f"{self.coarsest_level}")
            self.level = level
        level = self.level
        if dc_px is None or not math.isfinite(dc_px):
            # Nothing confident at the centre: hold, and let the next frame try again.
            self._calm_cycles = 0
            return VergenceStep(level, None, None, 0.0, level, False)
        error = self.error_deg(dc_px)
        derivative = 0.0 if self._previous_error is None else error - self._previous_error
        self._previous_error = error
        delta = self.gains.kp * error + self.gains.kd * derivative
        if level > self.converging_level and abs(dc_px) < 0.5 * measurable_px(level - 1):
            self.level = level - 1
        if level == self.converging_level and abs(dc_px) < self.converge_px:
            self._calm_cycles += 1
        else:
            self._calm_cycles = 0
        return VergenceStep(level, dc_px, error, delta, self.level,
                            self._calm_cycles >= self.converge_cycles)
