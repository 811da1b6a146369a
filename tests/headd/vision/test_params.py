"""Phase parameters are checked where they are made: a bad one names itself, instead of
failing deep in the pyramid (an AssertionError, or a broadcast error for row_step 3)."""

import math

import numpy as np
import pytest

from headd.vision import disparity_map
from headd.vision.params import DEFAULT_PARAMS, PhaseParams


@pytest.mark.parametrize(("field", "value"), [
    ("iterations", 0), ("refine_iterations", 0), ("refine_iterations", 1.5),
    ("row_step", 3), ("row_step", 0), ("percentile", math.nan), ("percentile", 0.0),
    ("image_threshold", 1.0), ("sum_threshold", -0.1), ("outlier_px", 0.0),
    ("model", "global"), ("confidence_rule", "best"), ("min_frequency", math.nan),
])
def test_a_bad_parameter_is_named(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=rf"^phase parameters: {field} "):
        PhaseParams(**{field: value})


def test_the_defaults_and_their_alternatives_are_allowed() -> None:
    assert PhaseParams() == DEFAULT_PARAMS
    PhaseParams(row_step=1, model="constant", confidence_rule="paper", iterations=1)


def test_row_step_one_still_measures() -> None:
    rng = np.random.default_rng(1)
    left = (rng.random((64, 96)) * 255).astype(np.float32)
    right = np.roll(left, -2, axis=1)
    d, reliable = disparity_map(left, right, params=PhaseParams(row_step=1))
    assert np.median(d[reliable]) == pytest.approx(2.0, abs=0.2)
