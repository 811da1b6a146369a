"""Control: vergence (eq. 8, coarse to fine) and gaze (confidence maxima, saccades)."""

from headd.control.gaze import Candidate, candidates, local_maxima, saccade, within_limits
from headd.control.vergence import (FAST, PAPER, GAIN_PRESETS, VergenceController, VergenceGains,
                                    VergenceStep, measurable_px)

__all__ = ["FAST", "PAPER", "GAIN_PRESETS", "Candidate", "VergenceController", "VergenceGains",
           "VergenceStep", "candidates", "local_maxima", "measurable_px", "saccade",
           "within_limits"]
