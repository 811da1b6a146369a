"""Vergence law, level switching, gaze candidates and saccade plans."""

from __future__ import annotations

import math

import numpy as np
import pytest

from headd.control import (
    FAST,
    PAPER,
    VergenceController,
    local_maxima,
    measurable_px,
    saccade,
    within_limits,
)
from headd.drivers.kinematics import direction_of
from headd.drivers.model import KIEL


def test_pd_law_of_eq_8():
    vc = VergenceController(PAPER, 700.0, coarsest_level=4)
    first = vc.step(70.0)
    e1 = math.degrees(math.atan2(70.0, 700.0))
    assert first.delta_deg == pytest.approx(0.3 * e1)
    second = vc.step(35.0)
    e2 = math.degrees(math.atan2(35.0, 700.0))
    assert second.delta_deg == pytest.approx(0.3 * e2 + 0.05 * (e2 - e1))


def test_levels_go_finer_one_at_a_time_and_convergence_needs_the_finest():
    vc = VergenceController(FAST, 700.0, coarsest_level=4, converge_px=0.25)
    seen = []
    for dc in (0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1):
        step = vc.step(dc)
        seen.append((step.level, step.converged))
    assert [lv for lv, _ in seen] == [4, 3, 2, 1, 0, 0, 0]
    assert [c for _, c in seen] == [False] * 5 + [True, True]


def test_told_the_finest_level_is_blind_it_converges_one_coarser_and_stays():
    vc = VergenceController(FAST, 700.0, coarsest_level=4, converge_px=0.25)
    assert [vc.step(0.1).level for _ in range(3)] == [4, 3, 2]
    vc.converge_at(1)
    seen = [vc.step(0.1, 1) for _ in range(3)]
    assert [(s.level, s.next_level, s.converged) for s in seen] == \
        [(1, 1, False), (1, 1, True), (1, 1, True)]
    vc.reset()
    assert vc.converging_level == 0
    with pytest.raises(ValueError, match="level 5 outside 0..4"):
        vc.converge_at(5)


def test_no_level_switch_while_the_disparity_is_large():
    vc = VergenceController(FAST, 700.0, coarsest_level=4)
    big = 0.5 * measurable_px(3) + 1
    assert vc.step(big).next_level == 4
    assert vc.step(0.5 * measurable_px(3) - 1).next_level == 3


def test_nothing_measured_holds_still():
    vc = VergenceController(FAST, 700.0, coarsest_level=4)
    step = vc.step(None)
    assert step.delta_deg == 0.0 and not step.converged and step.next_level == 4


def test_local_maxima_upper_left_to_lower_right():
    energy = np.zeros((20, 20), np.float32)
    energy[15, 3] = 5.0
    energy[4, 12] = 4.0
    energy[4, 2] = 3.0
    peaks = local_maxima(energy, energy > 0)
    assert [(r, c) for r, c, _ in peaks] == [(4, 2), (4, 12), (15, 3)]
    assert local_maxima(energy, energy > 0, rows=(10, 20))[0][:2] == (15, 3)


def test_saccade_stays_inside_the_soft_limits():
    start = {"pan": 0.0, "tilt": 0.0, "left_vergence": 2.0, "right_vergence": 2.0}
    near = saccade(KIEL, start, direction_of(-10.0, 2.0))
    assert near is not None and within_limits(KIEL, near) and near["pan"] == 0.0
    # Far to the side: the vergence axes cannot, so pan takes over.
    far = saccade(KIEL, start, direction_of(70.0, 0.0))
    assert far is not None and within_limits(KIEL, far) and far["pan"] > 30.0
    # Beyond every limit: no plan at all (never a command outside the soft limits).
    assert saccade(KIEL, start, direction_of(0.0, 80.0)) is None
    assert saccade(KIEL, start, direction_of(179.0, 0.0)) is None
