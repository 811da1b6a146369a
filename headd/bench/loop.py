"""``headd bench loop``: vergence cycles per second of the loop the daemon runs, in
fixations of the simulated lab: on lockstep time, rendering included and excluded; and
in real time, paced by the cameras' frames, over the in-process backend and over the
simulated TRC line, beside the frame rate and the line's own arithmetic."""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable, Iterator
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


@dataclass
class _PacedCycles:
    """Per cycle, as the loop reported it: its wall time, the bytes on the line so far,
    its frame's exposure stamp and its fixation's cycle index; and each cycle's times
    from its loop's timeline."""

    wall_s: list[float] = field(default_factory=list)
    line_bytes: list[int] = field(default_factory=list)
    exposure_s: list[float] = field(default_factory=list)
    index: list[int] = field(default_factory=list)
    times: list[Any] = field(default_factory=list)          # CycleTimes

    def steps(self, values: list[float]) -> list[float]:
        """Differences between consecutive cycles of one fixation."""
        return [b - a for a, b, i in zip(values, values[1:], self.index[1:], strict=False)
                if i > 1]

    def add_run(self, timeline: list[Any], first: int) -> None:
        """The times of the cycles recorded from ``first`` on, one run's."""
        from headd.bench.timeline import cycle_times

        self.times += cycle_times(timeline, dict(zip(self.index[first:],
                                                     self.exposure_s[first:], strict=True)))


def _paced_fixations(motion: Any, cameras: Any, model: Any, cycles: int,
                     line_bytes: Any, on_cycle: Callable[[Any], None] | None = None
                     ) -> _PacedCycles:
    """Fixations of the lab on the wall clock until ``cycles`` cycles have run, each cycle
    also given to ``on_cycle`` (as the daemon's publisher is)."""
    from headd.control import FixationFailed
    from headd.drivers.clock import WALL_CLOCK
    from headd.explorer import Explorer, ExploreSettings

    got = _PacedCycles()

    def record(cycle: Any) -> None:
        got.wall_s.append(time.perf_counter())
        got.line_bytes.append(line_bytes())
        got.exposure_s.append(cycle.exposure_s)
        got.index.append(cycle.index)
        if on_cycle is not None:
            on_cycle(cycle)

    explorer = Explorer(motion, cameras, model, WALL_CLOCK, ExploreSettings(),
                        on_cycle=record)
    for plan in _gaze_points(explorer):
        if len(got.index) >= cycles:
            break
        try:
            explorer.move_and_settle(plan)
        except FixationFailed:
            continue
        loop, first = explorer.vergence_loop(), len(got.index)
        try:
            loop.run()
        except FixationFailed:
            pass
        finally:
            got.add_run(loop.timeline, first)
    return got


def _paced_run(fps: float, line: str, baud: int | None, cycles: int, unit: int,
               wrap: Callable[[Any], Any] | None = None,
               on_cycle: Callable[[Any], None] | None = None) -> dict:
    """One real-time run: the simulated head on the wall clock, its cameras at ``fps``
    (given to ``wrap``, which may tap them, as the daemon's images do; each cycle to
    ``on_cycle``), driven in-process (``line`` "sim") or by the TRC driver over a pty at
    ``baud``."""
    from headd.drivers.clock import WALL_CLOCK
    from headd.drivers.model import KIEL
    from headd.drivers.trc import TrcController
    from headd.sim.backend import SimController, SimStereoCamera
    from headd.sim.mechanics import SimHead
    from headd.sim.pmac_server import PmacServer
    from headd.sim.scene import build_scene

    head = SimHead(KIEL, WALL_CLOCK, unit=unit)
    server = None
    if line == "trc":
        server = PmacServer(head, baudrate=baud or 38400)
        server.start()
        motion: Any = TrcController(KIEL, port=server.path, baudrate=baud or 38400,
                                    timeout_s=1.0, clock=WALL_CLOCK)
    else:
        motion = SimController(KIEL, clock=WALL_CLOCK, head=head)
    cameras = SimStereoCamera(KIEL, head, build_scene("lab"), clock=WALL_CLOCK, fps=fps,
                              threaded=True)
    seen = cameras if wrap is None else wrap(cameras)
    try:
        motion.open()
        seen.open()
        motion.activate()
        motion.home()
        motion.wait_homed(timeout_s=60.0)
        rendered, t0, began = cameras.rendered, time.perf_counter(), time.monotonic()
        got = _paced_fixations(motion, seen, KIEL, cycles,
                               (lambda: server.bytes_in + server.bytes_out) if server else
                               (lambda: 0), on_cycle)
        camera_hz = (cameras.rendered - rendered) / (time.perf_counter() - t0)
        window = (began, time.monotonic())
    finally:
        motion.close()
        seen.close()
        if server is not None:
            server.stop()
    from headd.bench.timeline import summary

    periods = got.steps(got.wall_s)
    frames = [round(d * fps) for d in got.steps(got.exposure_s)]
    rate = len(periods) / sum(periods)
    out: dict[str, Any] = {
        "fps": fps, "line": "in-process" if line == "sim" else f"trc pty {baud} baud",
        # What the simulated cameras managed to render: above it the loop cannot go.
        "camera_delivered_hz": round(camera_hz, 2),
        "cycles": len(got.index), "loop_hz": round(rate, 2),
        "loop_over_frame_rate": round(rate / fps, 3),
        "frames_skipped_per_cycle": round((sum(frames) - len(frames)) / max(1, len(frames)), 3),
        "frame_period_ms": round(1e3 / fps, 2),
        "within_5_percent": abs(rate / fps - 1.0) <= 0.05,
        # From the loop's timeline, per cycle: its own work (Dc, the control law), its
        # exchanges' time on the line (each to its reply), how much of the work the line
        # was busy for, and the exposure -> command latency.
        **summary(got.times),
        "fixations_window_s": [round(t, 3) for t in window],     # monotonic
        # Each fixation's first and last cycle (perf_counter: the monotonic clock on Linux).
        "fixation_spans_s": _spans(got)}
    line_ms = None
    if server is not None:
        per_cycle = statistics.median(got.steps([float(b) for b in got.line_bytes]))
        line_ms = per_cycle * 10.0 / (baud or 38400) * 1e3
        out.update({"bytes_per_cycle": per_cycle,
                    "line_ms_per_cycle": round(line_ms, 2),
                    "line_fits_a_frame_period": line_ms < 1e3 / fps})
    # The loop's own part of the latency, from the frame in hand: its work and the
    # line's time for the cycle's bytes, and 3 ms for the rest (issue 33).
    target = 3.0 + (line_ms or 0.0)
    out["frame_to_command_target_ms"] = round(target, 2)
    out["frame_to_command_within_target"] = (out["frame_to_command_ms"]["median"] or 0.0) <= target
    out["bound_by"] = _bound_by(out, line_ms, baud)
    return out


def _spans(got: _PacedCycles) -> list[list[float]]:
    spans: list[list[float]] = []
    for wall, index in zip(got.wall_s, got.index, strict=True):
        if index == 1 or not spans:
            spans.append([wall, wall])
        spans[-1][1] = wall
    return [[round(a, 4), round(b, 4)] for a, b in spans if b > a]


def _bound_by(run: dict[str, Any], line_ms: float | None, baud: int | None) -> str | None:
    """Why the loop ran below the frame rate, in figures (None: it did not)."""
    fps, period = run["fps"], run["frame_period_ms"]
    if run["within_5_percent"]:
        return None
    if line_ms is not None and line_ms >= period:
        return (f"the line: {run['bytes_per_cycle']:g} bytes x 10 bits / {baud} baud = "
                f"{line_ms:.1f} ms a cycle, over the {period:g} ms frame period")
    work, line, both, busy = (run[k] or 0.0 for k in (
        "work_ms_median", "line_busy_ms_median", "overlap_ms_median", "cycle_busy_ms_median"))
    if busy >= 0.8 * period:
        return (f"the cycle's own time: {busy:g} ms from the frame in hand to the next grab, "
                f"{work:g} ms of work and {line:g} ms on the line, {both:g} ms of them at "
                f"once (medians), in the {period:g} ms frame period: a cycle that runs over "
                "misses a frame")
    if run["camera_delivered_hz"] < 0.95 * fps:
        return (f"the simulator's rendering: on this machine the simulated cameras "
                f"delivered {run['camera_delivered_hz']:g} of {fps:g} frames a second")
    return (f"frames missed: {run['frames_skipped_per_cycle']:g} a cycle, with {busy:.1f} ms "
            f"from the frame in hand to the next grab (median) in the {period:g} ms period")


def bench_paced(cycles: int, unit: int) -> list[dict[str, Any]]:
    """The loop in real time at 25 and 60 fps, in-process and over the TRC line at 38400
    and 115200 baud."""
    return [_paced_run(fps, line, baud, cycles, unit) for fps in (25.0, 60.0)
            for line, baud in (("sim", None), ("trc", 38400), ("trc", 115200))]


def bench_loop(args: argparse.Namespace) -> dict[str, Any]:
    """Vergence control cycles per second on the simulated head, in the loop the daemon
    runs: fixations of the lab (a saccade to each gaze point of each view, then the loop
    from the coarsest level down until it converges), at least ``--cycles`` cycles in
    all. Each cycle grabs a newly rendered pair, reads the axes, measures Dc, applies the
    control law and commands the left axis. Rendering included: the loop's wall time;
    excluded: less the time its grabs took. By level: the loop's own record of each
    cycle's work (grab, state read, Dc, control law, move), its grab subtracted."""
    from headd.control import VergenceLoop
    from headd.simrig import SimRig

    with SimRig.build("lab", unit=args.unit) as rig:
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
                        "rendering_faster_than_the_camera": included >= 25.0},
            "real_time": {"unit": args.unit, "runs": bench_paced(args.paced_cycles, args.unit)}}


def with_and_without(rounds: int, cycles: int, unit: int, fps: float,
                     tapped: Callable[[], tuple[dict, dict[str, Any]]]) -> dict[str, Any]:
    """``rounds`` of a paced run without, then one with, something that rides on the loop
    (``tapped()`` runs the latter: its run, and what it adds to the round): each round's
    loop rates and their ratio, the median ratio and whether it is within 5 %."""
    out = []
    for _ in range(rounds):
        plain = _paced_run(fps, "sim", None, cycles, unit)
        run, extra = tapped()
        out.append({"loop_hz_without": plain["loop_hz"], "loop_hz_with": run["loop_hz"],
                    "ratio": round(run["loop_hz"] / plain["loop_hz"], 3),
                    "work_ms_median_without": plain["work_ms_median"],
                    "work_ms_median_with": run["work_ms_median"], **extra})
    ratios = [r["ratio"] for r in out]
    ratio = statistics.median(ratios)
    return {"rounds": out, "ratio": round(ratio, 3), "ratio_range": [min(ratios), max(ratios)],
            "targets": {"loop_rate_within_5_percent": abs(ratio - 1.0) <= 0.05}}
