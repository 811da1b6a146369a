"""The vergence loop on a head (Hansen & Sommer §5.3b): each cycle grabs a pair, measures
the centre disparity Dc, steps the :class:`VergenceController` and turns the left camera;
until the fixation converges at the finest level (or the finest that sees the centre:
``LoopSettings.blind_levels``), or for a fixed number of cycles.

The grab paces the loop: it waits for the cameras' next frame, so the loop runs at
their frame rate (a camera that does not run free, an off-line renderer, is paced by a
sleep of ``cycle_s``). The joint angles of a cycle are those at its frame's exposure
time, interpolated from the reads of the axes (:class:`JointHistory`), not read after
the grab; and a cycle reads and commands only the left vergence axis, the one a
fixation moves (pan, tilt and the right camera are read once, at the start). A frame
delivered half a period or more after its exposure has the axis read at the end of the
cycle before, after its move (the two reads bracket it); one delivered at once (no
latency: its exposure is later than every read) has it read after its grab. A read is
of the axis's position alone, its full state (a fault, a limit, the amplifier) once
``LoopSettings.state_s`` has passed since the last. Over a serial line
(``MotionController.serial_line``: a read of one axis's position is 2.3 ms at 38400
baud, its full state 7 ms) Dc is measured on the vision's helper thread while the loop
thread reads the axis: the read of a frame delivered at once, or, for one delivered a period or
more late, the read for the next frame, exposed already; the move goes as soon as Dc and
the read are in. So a cycle takes the longer of its read and its Dc and then its move,
not their sum, and the line stays the loop thread's, a stop waiting only for the
exchange under way.

This is the one loop: the explorer's fixations (and so the daemon's), the step response
experiment and ``headd bench loop`` all run it. It waits only through the injected
clock, so on the simulator's lockstep clock it runs in simulated time.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from headd.control.history import JointHistory
from headd.control.vergence import FAST, VergenceController, VergenceGains, VergenceStep
from headd.drivers.clock import Clock
from headd.drivers.errors import FaultError, LimitError
from headd.drivers.interface import (
    MotionController,
    StereoCamera,
    StereoFrame,
    check_soft_limit,
)
from headd.drivers.model import HeadModel
from headd.vision import center_disparity, correlation_shift, max_levels
from headd.vision.concurrency import on_helper

MOVING = ("left_vergence",)            # the one axis a fixation moves
GRAB, WORK, READ, MOVE = "grab", "work", "read", "move"      # what a Span is of


class FixationFailed(Exception):
    """This gaze point could not be fixated (the reason is the message)."""


class Cancelled(Exception):
    """The exploration or fixation was stopped from outside."""


def check_cancel(cancel: threading.Event) -> None:
    """Raise :class:`Cancelled` once ``cancel`` is set."""
    if cancel.is_set():
        raise Cancelled("stopped")


@dataclass(frozen=True)
class LoopSettings:
    gains: VergenceGains = FAST
    cycle_s: float = 0.04               # a cycle of a camera that does not run free
    max_cycles: int = 60                # per fixation
    max_blind_cycles: int = 8           # cycles in a row with nothing confident: give up
    max_climbs: int = 3                 # returns to a coarser level before giving up
    # The finest levels a centre may be blind at (a flat patch, a texture of coarse scale
    # only): the fixation converges at the finest level that sees it, no coarser than this
    # (chosen on the lab's seeds 10-14, photo textures: docs/calibration.md).
    blind_levels: int = 2
    search_px: int = 8                  # correlation search range, coarsest level pixels
    finest_level: int = 0
    converge_px: float = 0.25
    # A cycle reads the moving axis's position alone; its full state (velocity, status:
    # a fault, a limit switch, the amplifier) at most this long after the last full read
    # [s of the clock], so a fault the controller reports ends the fixation within it
    # and one cycle (docs/design.md, §5 "From a frame to a published depth").
    state_s: float = 0.1


@dataclass(frozen=True)
class Span:
    """A stretch of a run on its clock: a cycle's grab (the wait for its frame), its own
    work (WORK: Dc, the control law) or one of its exchanges with the controller (READ,
    MOVE), each to its reply."""

    cycle: int                          # the loop's cycle (0: before the first)
    what: str
    began_s: float
    ended_s: float


@dataclass(frozen=True)
class LoopCycle:
    """One cycle as the loop ran it, given to ``on_cycle`` once its move is sent."""

    index: int                          # 1 for the first cycle of a run
    step: VergenceStep                  # the level measured at, Dc, the correction, converged
    joints: dict[str, float]            # the encoder angles at this cycle's exposure
    work_s: float                       # wall time of the grab, state read, Dc, control law
    #                                     and move
    exposure_s: float = math.nan        # clock time of this cycle's frame's exposure


@dataclass(frozen=True)
class LoopResult:
    """The last cycle of a run: at convergence, unless a fixed number of cycles was run."""

    joints: dict[str, float]            # the encoder angles at ``frame``'s exposure
    residual_px: float                  # Dc measured on ``frame`` (NaN: nothing measured)
    cycles: int
    frame: StereoFrame
    converged_at: int | None            # the first cycle that converged


class VergenceLoop:
    """The vergence loop of one head. ``on_cycle`` sees every cycle (the daemon publishes
    it, an experiment records it); ``disturb`` maps each measured Dc to the one the
    controller is given (an experiment's measurement noise). The left camera is never
    commanded beyond its soft limits: a step that would leave them fails the fixation."""

    def __init__(self, motion: MotionController, cameras: StereoCamera, model: HeadModel,
                 clock: Clock, settings: LoopSettings = LoopSettings(), *,
                 on_cycle: Callable[[LoopCycle], None] | None = None,
                 disturb: Callable[[float], float] | None = None,
                 cancel: threading.Event | None = None) -> None:
        self.motion = motion
        self.cameras = cameras
        self.model = model
        self.clock = clock
        self.settings = settings
        self.on_cycle = on_cycle
        self.disturb = disturb
        self.cancel = cancel or threading.Event()
        cam = model.camera
        # The loop starts one level above the pyramid's top (32x30 at 512x480): there the
        # correlation search has enough pixels; phase takes over below it.
        self.coarsest_level = max(0, max_levels((cam.height, cam.width)) - 2)
        # A vergence count moves the image by f tan(resolution): a loop asked for less than
        # half of that would chase between two counts for ever (0.96 px for the humanoid head).
        count_px = cam.focal_px * math.tan(math.radians(
            model.axes["left_vergence"].resolution_deg))
        self.converge_px = max(settings.converge_px, 0.55 * count_px)
        # The last run's work and exchanges with the controller, on the clock.
        self.timeline: list[Span] = []
        self._full_read_s = -math.inf          # clock time of the last read of full states

    def run(self, start_level: int | None = None, *, cycles: int | None = None) -> LoopResult:
        """Verge from the coarsest level (or ``start_level``, when the cameras are known to
        be nearly verged already) down, until converged; or, with ``cycles``, for exactly
        that many cycles, converged or not (an experiment's fixed window). Raises
        FixationFailed (and Cancelled). The run's grabs, work and exchanges with the
        controller are in :attr:`timeline` afterwards."""
        s = self.settings
        if cycles is not None and cycles < 1:
            raise ValueError(f"cycles {cycles}: allowed is an integer >= 1")
        vc = VergenceController(s.gains, self.model.camera.focal_px,
                                coarsest_level=self.coarsest_level,
                                finest_level=s.finest_level, converge_px=self.converge_px)
        vc.reset(start_level)
        self.timeline = []
        self._full_read_s = -math.inf
        history = JointHistory()
        self._read(history, None, 0)
        # Over a serial line a read takes milliseconds: Dc is measured meanwhile, on the
        # vision's helper thread (the line stays the loop thread's: a stop waits for
        # nothing but the exchange under way). One thread for every run: a thread of each
        # run's own took a malloc arena of its own each time, and a minute's soak grew
        # the daemon by 47 MB. A run ended by an error or a stop does not wait for a Dc
        # in flight (the caller's stop goes out now); that Dc ends on the helper unused.
        return self._cycles(vc, history, self.motion.serial_line, cycles)

    def _cycles(self, vc: VergenceController, history: JointHistory, pipelined: bool,
                cycles: int | None) -> LoopResult:
        s = self.settings
        blind = climbs = 0
        converged_at: int | None = None
        period = s.cycle_s               # of the frames: a guess, then from their stamps
        last_exposed = math.nan
        for index in range(1, (s.max_cycles if cycles is None else cycles) + 1):
            check_cancel(self.cancel)
            t0, grabbing = time.perf_counter(), self.clock.monotonic()
            frame = self.cameras.grab()
            grabbed = self.clock.monotonic()
            self.timeline.append(Span(index, GRAB, grabbing, grabbed))
            exposed = frame.t_left
            if exposed > last_exposed:
                period = min(period, exposed - last_exposed)
            last_exposed = exposed
            # A frame delivered half a period or more after its exposure: the next one is
            # exposed before this cycle ends, so a read at its end brackets it; a period or
            # more after, the next one is exposed already, and over a line the read for it
            # is taken now, while Dc is measured.
            late = grabbed - exposed >= 0.5 * period
            ahead = pipelined and grabbed - exposed >= period
            read = ahead or not history.covers(exposed, MOVING)
            asked = vc.level
            level, dc = self._measure(frame, asked, history, read, pipelined, index)
            stepping = self.clock.monotonic()
            joints = history.at(exposed)
            climbs = self._judge_level(vc, asked, level, climbs)
            if dc is not None and self.disturb is not None:
                dc = self.disturb(dc)
            step = vc.step(dc, level)
            self.timeline.append(Span(index, WORK, stepping, self.clock.monotonic()))
            blind = blind + 1 if dc is None else 0
            residual = math.nan if dc is None else float(dc)
            first = step.converged and converged_at is None
            converged_at = index if first else converged_at
            ends = (first and cycles is None) or blind >= s.max_blind_cycles
            refused = None
            if not ends:
                if step.delta_deg:       # sent as soon as known, before anyone is told
                    refused = self._turn_left(history, index,
                                              joints["left_vergence"] + step.delta_deg)
                if late and not ahead and refused is None:
                    self._read(history, MOVING, index)    # brackets the next exposure
            if self.on_cycle is not None:
                self.on_cycle(LoopCycle(index, step, joints, time.perf_counter() - t0,
                                        exposed))
            if refused is not None:
                raise refused
            if blind >= s.max_blind_cycles:
                raise FixationFailed(f"nothing confident at the centre for {blind} cycles")
            if ends:
                return LoopResult(joints, residual, index, frame, index)
            if not self.cameras.paced:
                self.clock.sleep(s.cycle_s)
        if cycles is None:
            raise FixationFailed(f"not converged after {s.max_cycles} cycles")
        return LoopResult(joints, residual, cycles, frame, converged_at)

    def _measure(self, frame: StereoFrame, level: int, history: JointHistory, read: bool,
                 pipelined: bool, index: int) -> tuple[int, float | None]:
        """Dc of ``frame`` asked at ``level`` (:meth:`measure_centre`), the read of the
        moving axis first where ``read``: ``pipelined`` (over a line), meanwhile on the
        vision's helper thread."""
        timeline = self.timeline         # this run's: a Dc a failed run left may end late

        def timed() -> tuple[int, float | None]:
            began = self.clock.monotonic()
            found = self.measure_centre(frame.left, frame.right, level)
            timeline.append(Span(index, WORK, began, self.clock.monotonic()))
            return found

        if not read:
            return timed()
        if not pipelined:
            self._read(history, MOVING, index)
            return timed()
        found = on_helper(timed)
        self._read(history, MOVING, index)
        return found.result()

    def _judge_level(self, vc: VergenceController, asked: int, level: int,
                     climbs: int) -> int:
        """The climbs back to a coarser level so far, after Dc asked at ``asked`` was
        measured at ``level``; converging at the finest level that sees the centre."""
        s = self.settings
        if asked < level <= s.finest_level + s.blind_levels:
            vc.converge_at(level)   # blind at the finest levels: converge where it sees
        elif level > asked:
            climbs += 1
            if climbs > s.max_climbs:
                raise FixationFailed("the pyramid levels disagree about the disparity "
                                     "(a depth edge, or texture at one scale only)")
        return climbs

    def _read(self, history: JointHistory, names: tuple[str, ...] | None,
              index: int) -> None:
        """Read ``names`` (None: every axis) into ``history``, stamped with the middle of
        the transaction: their positions alone, or their full states where the last full
        read is ``LoopSettings.state_s`` old (or there was none) — a fault, limit switch
        or amplifier off in them raises :class:`FaultError` (the caller stops the axes)."""
        began = self.clock.monotonic()
        if names is not None and began - self._full_read_s < self.settings.state_s:
            positions = self.motion.read_positions(names)
        else:
            states = (self.motion.read_state() if names is None
                      else self.motion.read_axes(names))
            self._full_read_s = began
            positions = {n: st.position_deg for n, st in states.items()}
            for name in MOVING:
                state = states.get(name)
                if state is not None and (state.fault or state.limit is not None
                                          or not state.enabled):
                    raise FaultError(f"vergence loop: {name} "
                                     f"{state.fault_reason or 'amplifier off'}", axis=name)
        ended = self.clock.monotonic()
        history.add(0.5 * (began + ended), positions)
        self.timeline.append(Span(index, READ, began, ended))

    def _turn_left(self, history: JointHistory, index: int,
                   target_deg: float) -> FixationFailed | None:
        """Send the left camera to ``target_deg`` unless a stop came first (the cancel,
        looked at with the line held: a stop is never undone); the failure of the
        fixation instead if that is beyond its soft limits (never clipped)."""
        axis = self.model.axes["left_vergence"]
        try:
            check_soft_limit(axis, target_deg)
        except LimitError as err:
            return FixationFailed(f"vergence step: {err}")
        began = self.clock.monotonic()
        self.motion.move({axis.name: target_deg}, check=lambda: check_cancel(self.cancel))
        ended = self.clock.monotonic()
        history.add_move(ended, axis, target_deg)
        self.timeline.append(Span(index, MOVE, began, ended))
        return None

    def measure_centre(self, left: np.ndarray, right: np.ndarray,
                       level: int) -> tuple[int, float | None]:
        """Dc at ``level`` in the paper's 3x3 window; if that is blank, in a 7x7 one; if
        still nothing, one level coarser, 3x3 then 7x7 (some texture is confident at one
        scale only).
        Returns the level that measured, and Dc or None. At the coarsest control level,
        where a vergence loop starts, Dc comes from a correlation search instead, whose
        range (+-``search_px`` of that level) phase does not have."""
        if level == self.coarsest_level:
            found = correlation_shift(left, right, level, max_shift=self.settings.search_px)
            if found is not None:
                return level, found[0]
            # Nothing alike over the whole patch (it may span two depths): the phase,
            # local to the centre, may still see it.
        tries = [(level, 3), (level, 7)]
        if level < self.coarsest_level:
            tries += [(level + 1, 3), (level + 1, 7)]
        for lv, window in tries:
            dc = center_disparity(left, right, lv, window=window)
            if dc is not None:
                return lv, dc
        return level, None
