"""Control: vergence (eq. 8, coarse to fine, and the loop that runs it) and gaze
(confidence maxima, saccades)."""

from headd.control.gaze import Candidate, candidates, local_maxima, saccade, within_limits
from headd.control.loop import (
                                Cancelled,
                                FixationFailed,
                                LoopCycle,
                                LoopResult,
                                LoopSettings,
                                VergenceLoop,
                                check_cancel,
)
from headd.control.vergence import (
                                FAST,
                                GAIN_PRESETS,
                                PAPER,
                                VergenceController,
                                VergenceGains,
                                VergenceStep,
                                measurable_px,
)

__all__ = ["FAST", "PAPER", "GAIN_PRESETS", "Cancelled", "Candidate", "FixationFailed",
           "LoopCycle", "LoopResult", "LoopSettings", "VergenceController", "VergenceGains",
           "VergenceLoop", "VergenceStep", "candidates", "check_cancel", "local_maxima",
           "measurable_px", "saccade", "within_limits"]
