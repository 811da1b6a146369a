"""The cyclopean depth map Z(gamma, theta) at 1 degree (Hansen & Sommer §5.2)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class DepthMap:
    """Depths by direction, in cells of ``resolution_deg``; a cell measured more than once
    keeps every sample and reports their median."""

    resolution_deg: float = 1.0
    cells: dict[tuple[int, int], list[float]] = field(default_factory=dict)
    max_samples: int = 16

    def key(self, azimuth_deg: float, elevation_deg: float) -> tuple[int, int]:
        r = self.resolution_deg
        return int(round(azimuth_deg / r)), int(round(elevation_deg / r))

    def add(self, azimuth_deg: float, elevation_deg: float, z_mm: float) -> None:
        if not (math.isfinite(azimuth_deg) and math.isfinite(elevation_deg)
                and math.isfinite(z_mm) and z_mm > 0):
            raise ValueError(f"not a depth sample: ({azimuth_deg}, {elevation_deg}, {z_mm})")
        samples = self.cells.setdefault(self.key(azimuth_deg, elevation_deg), [])
        samples.append(z_mm)
        if len(samples) > self.max_samples:      # a long-running daemon: keep the latest
            del samples[0]

    def measured_near(self, azimuth_deg: float, elevation_deg: float,
                      within_deg: float | None = None) -> bool:
        """Whether a direction within ``within_deg`` (default: one cell) was measured."""
        reach = self.resolution_deg if within_deg is None else within_deg
        r = self.resolution_deg
        n = int(math.ceil(reach / r))
        ka, ke = self.key(azimuth_deg, elevation_deg)
        for da in range(-n, n + 1):
            for de in range(-n, n + 1):
                if (ka + da, ke + de) in self.cells and math.hypot(
                        (ka + da) * r - azimuth_deg, (ke + de) * r - elevation_deg) <= reach:
                    return True
        return False

    def __len__(self) -> int:
        return len(self.cells)

    def depth(self, azimuth_deg: float, elevation_deg: float) -> float | None:
        samples = self.cells.get(self.key(azimuth_deg, elevation_deg))
        return float(np.median(samples)) if samples else None

    def points(self) -> list[tuple[float, float, float]]:
        """(azimuth, elevation, Z) per measured cell, sorted by elevation then azimuth."""
        r = self.resolution_deg
        return sorted(((ka * r, ke * r, float(np.median(v))) for (ka, ke), v in
                       self.cells.items()), key=lambda p: (p[1], p[0]))

    def to_json(self) -> dict[str, Any]:
        return {"resolution_deg": self.resolution_deg,
                "cells": [{"azimuth_deg": a, "elevation_deg": e, "z_mm": round(z, 2)}
                          for a, e, z in self.points()]}
