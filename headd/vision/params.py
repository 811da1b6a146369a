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
    # The paper's 20 % and 40 % kept 7 % of real crops' centres, and worse pixels than
    # these (headd bench vision --real; headd.vision.confidence).
    image_threshold: float = 0.05      # of each image's maximum magnitude
    sum_threshold: float = 0.10        # of the maximum of the summed magnitudes
    relative_floor: float = 1e-3       # magnitudes below this x mean intensity: no texture
    max_frequency_mismatch: float = 0.5   # |phi_l' - phi_r'| / w above this: a singularity
    min_frequency: float = 0.3         # phi' / w below this (either image): a singularity
    #   (0.5: a real pair's crops 22 % covered at 0.35 px median error, 0.3: 34 % at 0.36)
    iterations: int = 2                # warp-and-remeasure passes at the coarsest level
    refine_iterations: int = 1         # at the finer levels, which start from an estimate
    outlier_px: float = 0.5            # finest level: off the 3x3 median by more: unreliable
    min_match: float = 0.5             # finest level: the pair's local correlation, warped
    match_window: int = 9              # by the map, below this over about this many px
    #                                    square: unreliable (min_match 0: no check)
    row_step: int = 2                  # phases on every 2nd row (1 or 2; see GaborFilter.respond)
    # The finest level's checks and mends (headd.vision.consistency, headd.vision.spans);
    # chosen on the tuning set of headd bench vision --real (docs/vision.md).
    consistency_px: float = 1.0        # left-right check: the match points back within
    #                                    this (0: no check)
    smooth_window: int = 5             # measured pixels averaged over this window (1: not)
    fill_span_px: int = 64             # flat spans up to this long filled (0: none)
    fill_slope: float = 0.2            # ... if their ends differ by at most 1 + this x length
    fill_agreement_px: float = 2.0     # ... and the line is within this of the descent's
    retry_valid_below: float = 0.10    # fewer valid: the map made again, 3 levels (dense)
    fill_texture: float = 0.10         # texture ends a span: left magnitude over this
    #                                    fraction of its maximum (the confidence rule's)

    def __post_init__(self) -> None:
        problems = [f"{name} {getattr(self, name)!r}: {rule}" for name, bad, rule in (
            ("model", self.model not in ("local", "constant"), "allowed: local, constant"),
            ("confidence_rule", self.confidence_rule not in ("robust", "paper"),
             "allowed: robust, paper"),
            ("percentile", not 0.0 < self.percentile <= 100.0, "allowed: (0, 100]"),
            ("image_threshold", not 0.0 <= self.image_threshold < 1.0, "allowed: [0, 1)"),
            ("sum_threshold", not 0.0 <= self.sum_threshold < 1.0, "allowed: [0, 1)"),
            ("relative_floor", not self.relative_floor >= 0.0, "allowed: >= 0"),
            ("max_frequency_mismatch", not self.max_frequency_mismatch > 0.0, "allowed: > 0"),
            ("min_frequency", not 0.0 <= self.min_frequency < 1.0, "allowed: [0, 1)"),
            # Every level needs a pass: the finest one's is the measurement itself.
            ("iterations", not _whole(self.iterations, 1), "allowed: a whole number >= 1"),
            ("refine_iterations", not _whole(self.refine_iterations, 1),
             "allowed: a whole number >= 1"),
            ("outlier_px", not self.outlier_px > 0.0, "allowed: > 0"),
            ("min_match", not 0.0 <= self.min_match < 1.0, "allowed: [0, 1)"),
            ("match_window", not _whole(self.match_window, 3) or self.match_window % 2 == 0,
             "allowed: an odd whole number >= 3"),
            ("consistency_px", not self.consistency_px >= 0.0, "allowed: >= 0"),
            ("smooth_window", not _whole(self.smooth_window, 1) or self.smooth_window % 2 == 0,
             "allowed: an odd whole number >= 1"),
            ("fill_span_px", not _whole(self.fill_span_px, 0), "allowed: a whole number >= 0"),
            ("fill_slope", not self.fill_slope >= 0.0, "allowed: >= 0"),
            ("fill_agreement_px", not self.fill_agreement_px > 0.0, "allowed: > 0"),
            ("retry_valid_below", not 0.0 <= self.retry_valid_below <= 1.0,
             "allowed: [0, 1]"),
            ("fill_texture", not 0.0 < self.fill_texture < 1.0, "allowed: (0, 1)"),
            # Scratch buffers and the border mask are laid out for 1 or 2 rows per phase row.
            ("row_step", self.row_step not in (1, 2) or isinstance(self.row_step, bool),
             "allowed: 1 or 2"),
        ) if bad]
        if problems:
            raise ValueError("phase parameters: " + "; ".join(problems))


def _whole(value: object, least: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= least


DEFAULT_PARAMS = PhaseParams()
