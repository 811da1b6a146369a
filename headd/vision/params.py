"""The parameters of the phase-based disparity measurement (Hansen & Sommer §3)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from headd.vision.gabor import DEFAULT_FILTER, GaborFilter

Model = Literal["local", "constant"]
ConfidenceRule = Literal["robust", "paper"]


@dataclass(frozen=True)
class PhaseParams:
    filter: GaborFilter = DEFAULT_FILTER
    model: Model = "local"
    confidence_rule: ConfidenceRule = "robust"
    percentile: float = 99.0           # the "maximum" of the robust rule
    image_threshold: float = 0.20      # of each image's maximum magnitude
    sum_threshold: float = 0.40        # of the maximum of the summed magnitudes
    relative_floor: float = 1e-3       # magnitudes below this x mean intensity: no texture
    max_frequency_mismatch: float = 0.5   # |phi_l' - phi_r'| / w above this: a singularity
    min_frequency: float = 0.5         # phi' / w below this (either image): a singularity
    iterations: int = 2                # warp-and-remeasure passes at the coarsest level
    refine_iterations: int = 1         # at the finer levels, which start from an estimate
    outlier_px: float = 0.5            # finest level: off the 3x3 median by more: unreliable
    row_step: int = 2                  # phases on every 2nd row (1 or 2; see GaborFilter.respond)


DEFAULT_PARAMS = PhaseParams()
