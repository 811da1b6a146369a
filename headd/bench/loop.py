"""``headd bench loop``: vergence cycles per second of the loop the daemon runs, in
fixations of the simulated lab, rendering included and excluded."""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

from headd.bench.common import machine


class _TimedGrabs:
    """A stereo camera whose every grab is timed (wall seconds, in ``seconds``)."""

    def __init__(self, cameras: Any) -> None:
        self._cameras = cameras
        self.seconds: list[float] = []

    def grab(self) -> Any:
        t0 = time.perf_counter()
        frame = self._cameras.grab()
        self.seconds.append(time.perf_counter() - t0)
        return frame

    def __getattr__(self, name: str) -> Any:
        return getattr(self._cameras, name)


def _gaze_points(explorer: Any) -> Iterator[dict[str, float]]:
    """Saccades to the gaze points of the lab, view after view as an exploration makes
    them, round after round."""
    from headd.control import saccade

    while True:
        found = False
        for pan in explorer.view_azimuths():
            explorer.look(pan)
            for cand in explorer.gaze_candidates():
                plan = saccade(explorer.model, explorer.joints(), cand.direction)
                if plan is not None:
                    found = True
                    yield plan
        if not found:
            raise RuntimeError("no gaze point in any view to fixate")


@dataclass
class _LoopTimes:
    cycles: list[tuple[Any, float]] = field(default_factory=list)  # record, its grab's s
    grabs_s: list[float] = field(default_factory=list)             # every grab of the loop
    loop_s: float = 0.0                                             # wall time in the loop
    failed: int = 0                                                 # fixations that failed


def _timed_fixations(rig: Any, cycles: int) -> _LoopTimes:
    """Fixations until at least ``cycles`` vergence cycles have run, timed (after one
    that is not)."""
    from headd.control import FixationFailed
    from headd.explorer import Explorer, ExploreSettings

    camera = _TimedGrabs(rig.cameras)
    records: list[Any] = []
    explorer = Explorer(rig.motion, camera, rig.model, rig.clock, ExploreSettings(),
                        on_cycle=records.append)
    times = _LoopTimes()
    warm_up = True                 # the first fixation warms OpenCV's and numpy's caches
    for plan in _gaze_points(explorer):
        if len(times.grabs_s) >= cycles:
            break
        try:
            explorer.move_and_settle(plan)
        except FixationFailed:
            continue
        loop = explorer.vergence_loop()
        records.clear()
        camera.seconds.clear()
        t0 = time.perf_counter()
        try:
            loop.run()
        except FixationFailed:
            times.failed += 0 if warm_up else 1
        if warm_up:
            warm_up = False
            continue
        times.loop_s += time.perf_counter() - t0
        # One grab a cycle; a cycle that failed before its record (the levels disagreed)
        # grabbed last.
        times.cycles += zip(records, camera.seconds, strict=False)
        times.grabs_s += camera.seconds
    return times


def bench_loop(args: argparse.Namespace) -> dict[str, Any]:
    """Vergence control cycles per second on the simulated head, in the loop the daemon
    runs: fixations of the lab (a saccade to each gaze point of each view, then the loop
    from the coarsest level down until it converges), at least ``--cycles`` cycles in
    all. Each cycle grabs a newly rendered pair, reads the axes, measures Dc, applies the
    control law and commands the left axis. Rendering included: the loop's wall time;
    excluded: less the time its grabs took. By level: the loop's own record of each
    cycle's work (grab, state read, Dc, control law), its grab subtracted."""
    from headd.control import VergenceLoop
    from headd.simrig import SimRig

    with SimRig.build("lab") as rig:
        times = _timed_fixations(rig, args.cycles)
        top = VergenceLoop(rig.motion, rig.cameras, rig.model, rig.clock).coarsest_level
    n = len(times.grabs_s)
    excluded = n / (times.loop_s - sum(times.grabs_s))
    included = n / times.loop_s
    levels = range(top, -1, -1)
    by_level: dict[int, list[float]] = {level: [] for level in levels}
    runs: list[list[Any]] = []
    for record, grab_s in times.cycles:
        by_level[record.step.level].append(record.work_s - grab_s)
        if record.index == 1:
            runs.append([])
        runs[-1].append(record)
    shown = next((run for run in runs if run[-1].step.converged), runs[0])
    return {"bench": "loop", "machine": machine(), "cycles": n,
            "fixations": len(runs), "fixations_failed": times.failed,
            # The levels of the first fixation that converged, cycle by cycle.
            "level_schedule": [r.step.level for r in shown],
            "cycles_by_level": {str(level): len(by_level[level]) for level in levels},
            "cycles_per_s_rendering_excluded": round(excluded, 1),
            "cycles_per_s_rendering_included": round(included, 1),
            "ms_per_cycle_by_level_rendering_excluded": {
                str(level): round(statistics.median(by_level[level]) * 1e3, 3)
                if by_level[level] else None for level in levels},
            "render_ms_per_pair": round(statistics.median(times.grabs_s) * 1e3, 3),
            "camera_frame_rate_hz": 25.0,
            "targets": {"at_least_100_cycles_per_s_rendering_excluded": excluded >= 100,
                        "rendering_faster_than_the_camera": included >= 25.0}}
