"""What headd bench loop reads from a loop's timeline (headd/bench/timeline.py): a cycle's
work, its exchanges' time, their overlap and the exposure -> command latency."""

from __future__ import annotations

import math

import pytest

from headd.bench.timeline import cycle_times, summary
from headd.control.loop import GRAB, MOVE, READ, WORK, Span


def test_a_cycle_whose_read_runs_under_its_dc_overlaps_by_the_shorter():
    """Cycle 1: frame exposed at 0, in hand at 2 ms; the read 2-10 ms while Dc runs 2-4
    ms, the control law 10-10.5 ms, the move 10.5-14 ms. Cycle 2 sends no move; its read
    runs 20-28 ms, its Dc 20-22 ms."""
    ms = 1e-3
    timeline = [Span(0, READ, -30 * ms, -20 * ms),
                Span(1, GRAB, -5 * ms, 2 * ms), Span(1, READ, 2 * ms, 10 * ms),
                Span(1, WORK, 2 * ms, 4 * ms), Span(1, WORK, 10 * ms, 10.5 * ms),
                Span(1, MOVE, 10.5 * ms, 14 * ms),
                Span(2, GRAB, 14 * ms, 19 * ms), Span(2, WORK, 20 * ms, 22 * ms),
                Span(2, READ, 20 * ms, 28 * ms), Span(2, WORK, 28 * ms, 28.5 * ms)]
    first, second = cycle_times(timeline, {1: 0.0, 2: 17 * ms})
    assert first.work_s == pytest.approx(2.5 * ms)
    assert first.line_s == pytest.approx(11.5 * ms)
    assert first.overlap_s == pytest.approx(2 * ms)       # all of Dc, none of the law
    assert (first.to_frame_s, first.to_command_s, first.command_s) == pytest.approx(
        (2 * ms, 8.5 * ms, 3.5 * ms))
    assert first.latency_s == pytest.approx(14 * ms)
    assert first.busy_s == pytest.approx(12 * ms) and math.isnan(second.busy_s)
    assert second.overlap_s == pytest.approx(2 * ms)
    assert math.isnan(second.command_s) and math.isnan(second.latency_s)
    out = summary([first, second])
    assert out["work_ms_median"] == 2.5 and out["overlap_ms_median"] == 2.0
    assert out["cycle_busy_ms_median"] == 12.0
    assert out["exposure_to_command_ms"] == {"median": 14.0, "p99": 14.0}
    assert out["frame_to_command_ms"] == {"median": 12.0, "p99": 12.0}
    assert out["exposure_to_command_parts_ms"] == {
        "exposure_to_frame": 2.0, "frame_to_command_sent": 8.5, "command_sent_to_taken": 3.5}
