"""What a vergence loop's timeline (``VergenceLoop.timeline``: its grabs, its work and its
exchanges with the controller, as :class:`headd.control.loop.Span`) says of each cycle: the
loop's own work, its exchanges' time on the line, how much of the work the line was busy
meanwhile, and the latency from the frame's exposure to the controller's taking the
cycle's command, in parts."""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass

import numpy as np

from headd.control.loop import GRAB, MOVE, READ, WORK, Span


@dataclass(frozen=True)
class CycleTimes:
    """One cycle, in seconds; the latencies NaN for a cycle that sent no move."""

    work_s: float           # the loop's own work: Dc and the control law
    line_s: float           # its read and move on the line (each exchange, to its reply)
    overlap_s: float        # of the work, the time some exchange was on the line
    to_frame_s: float       # exposure -> the grab returned (delivery, rendering)
    to_command_s: float     # the grab -> the command sent (Dc and the read, the control law)
    command_s: float        # the command sent -> the controller's reply to it
    busy_s: float           # the frame in hand -> the next grab: over a period, a frame
    #                         is missed (NaN: the run's last cycle)

    @property
    def latency_s(self) -> float:
        """Exposure -> the controller has the command."""
        return self.to_frame_s + self.to_command_s + self.command_s


def cycle_times(timeline: list[Span], exposures: dict[int, float]) -> list[CycleTimes]:
    """Each cycle of one run (``exposures``: its frame's exposure time by cycle index, on
    the timeline's clock), in order."""
    exchanges = [s for s in timeline if s.what in (READ, MOVE)]
    out = []
    for index in sorted(exposures):
        work = [s for s in timeline if s.cycle == index and s.what == WORK]
        grab = next((s for s in timeline if s.cycle == index and s.what == GRAB), None)
        if not work or grab is None:
            continue
        mine = [s for s in exchanges if s.cycle == index]
        move = next((s for s in mine if s.what == MOVE), None)
        grabbed = grab.ended_s
        following = [s.began_s for s in timeline if s.cycle == index + 1 and s.what == GRAB]
        nan = math.nan
        out.append(CycleTimes(
            work_s=sum(s.ended_s - s.began_s for s in work),
            line_s=sum(s.ended_s - s.began_s for s in mine),
            overlap_s=sum(max(0.0, min(w.ended_s, x.ended_s) - max(w.began_s, x.began_s))
                          for w in work for x in exchanges),
            to_frame_s=grabbed - exposures[index],
            to_command_s=nan if move is None else move.began_s - grabbed,
            command_s=nan if move is None else move.ended_s - move.began_s,
            busy_s=following[0] - grabbed if following else nan))
    return out


def summary(cycles: list[CycleTimes]) -> dict[str, object]:
    """Medians of the work, the line, their overlap and the loop thread's time from the
    frame in hand to the next grab (ms), and the latency from the exposure to the command
    taken (median and p99) with its parts' medians."""
    def ms(values: list[float]) -> float | None:
        return round(statistics.median(values) * 1e3, 2) if values else None

    def p99(values: list[float]) -> float | None:
        return round(float(np.percentile(values, 99)) * 1e3, 2) if values else None

    moved = [c for c in cycles if not math.isnan(c.command_s)]
    latency = [c.latency_s for c in moved]
    in_loop = [c.to_command_s + c.command_s for c in moved]
    return {
        "work_ms_median": ms([c.work_s for c in cycles]),
        "line_busy_ms_median": ms([c.line_s for c in cycles]),
        "overlap_ms_median": ms([c.overlap_s for c in cycles]),
        "cycle_busy_ms_median": ms([c.busy_s for c in cycles if not math.isnan(c.busy_s)]),
        "exposure_to_command_ms": {"median": ms(latency), "p99": p99(latency)},
        "exposure_to_command_parts_ms": {
            "exposure_to_frame": ms([c.to_frame_s for c in moved]),
            "frame_to_command_sent": ms([c.to_command_s for c in moved]),
            "command_sent_to_taken": ms([c.command_s for c in moved])},
        "frame_to_command_ms": {"median": ms(in_loop), "p99": p99(in_loop)}}
