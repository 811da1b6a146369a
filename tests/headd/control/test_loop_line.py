"""The vergence loop over the TRC line (headd/control/loop.py, issue 33): the driver on
a real pty with the simulated controller at 38400 baud on the other end, the simulated
cameras running free at 25 fps on the wall clock. The loop's read is on the line while
it measures Dc; a stop during the pipelined loop reaches the wire at once and no move of
the loop follows it; garbage on the line is a clear error and the axes stop."""

from __future__ import annotations

import dataclasses
import re
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pytest

from headd.control import Cancelled, LoopCycle, LoopSettings, VergenceLoop
from headd.control.loop import MOVE, READ, WORK
from headd.depth import symmetric_angles
from headd.drivers.clock import WALL_CLOCK
from headd.drivers.errors import (
    FaultError,
    HeadTimeoutError,
    ProtocolError,
    RefusedQueryError,
)
from headd.drivers.model import KIEL
from headd.drivers.trc import TrcController
from headd.explorer import Explorer, ExploreSettings
from headd.sim.backend import SimStereoCamera
from headd.sim.mechanics import SimHead
from headd.sim.pmac_server import PmacServer
from headd.sim.scene import build_scene
from headd.vision.concurrency import on_helper

BAUD = 38400
STOP_ALL = b"#1J/ #2J/ #3J/ #4J/"


@dataclass
class Line:
    head: SimHead
    server: PmacServer
    motion: TrcController
    cameras: SimStereoCamera

    def lines_since(self, count: int) -> list[bytes]:
        """The command lines the controller received after its ``count``-th."""
        lines = list(self.server.lines)
        return lines[len(lines) - (self.server.line_count - count):]

    def moving(self) -> list[str]:
        with self.head.lock:
            self.head.update()
            return [n for n, a in self.head.by_name.items() if a.moving]


@pytest.fixture
def line(request) -> Iterator[Line]:
    """The head homed, the right camera on a plane 2 m away, the left 2 deg off; the
    cameras at 25 fps (or the frame rate a test gives as the fixture's parameter)."""
    fps = getattr(request, "param", 25.0)
    head = SimHead(KIEL, WALL_CLOCK)
    server = PmacServer(head, baudrate=BAUD)
    server.start()
    motion = TrcController(KIEL, port=server.path, baudrate=BAUD, timeout_s=1.0)
    cameras = SimStereoCamera(KIEL, head, build_scene("plane"), clock=WALL_CLOCK, fps=fps,
                              threaded=True)
    try:
        motion.open()
        motion.activate()
        motion.home()
        motion.wait_homed(timeout_s=30.0)
        a = symmetric_angles(2000.0, KIEL.geometry.baseline_mm)
        motion.move({"left_vergence": a - 2.0, "right_vergence": a})
        motion.wait_in_position(timeout_s=10.0)
        cameras.open()
        yield Line(head, server, motion, cameras)
    finally:
        cameras.close()
        motion.close()
        server.stop()


class DcWatched(VergenceLoop):
    """The loop, saying when it begins to measure each cycle's Dc (``measuring``, cleared
    by each grab)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.measuring = threading.Event()

    def measure_centre(self, *args, **kwargs):
        self.measuring.set()
        return super().measure_centre(*args, **kwargs)


class Grabs:
    """The cameras; each grab clears the loop's ``measuring``."""

    def __init__(self, cameras: SimStereoCamera) -> None:
        self._cameras = cameras
        self.loop: DcWatched | None = None

    def grab(self):
        frame = self._cameras.grab()
        assert self.loop is not None
        self.loop.measuring.clear()
        return frame

    def __getattr__(self, name):
        return getattr(self._cameras, name)


class HeldReads:
    """The controller, its reads of the left vergence axis held until the loop measures
    Dc (for one second at most): a loop that measures only once it has read waits."""

    def __init__(self, motion: TrcController) -> None:
        self._motion = motion
        self.loop: DcWatched | None = None
        self.held: list[bool] = []           # per read: whether Dc began while it was held

    def read_axes(self, names):
        self._hold()
        return self._motion.read_axes(names)

    def read_positions(self, names):
        self._hold()
        return self._motion.read_positions(names)

    def _hold(self) -> None:
        assert self.loop is not None
        self.held.append(self.loop.measuring.wait(timeout=1.0))

    def __getattr__(self, name):
        return getattr(self._motion, name)


def test_over_the_line_the_read_is_on_the_wire_while_dc_is_measured(line):
    """The ideal unit's frames come as they are exposed, so each cycle reads the axis
    after its grab: that read is under way while the loop measures the cycle's Dc (held
    until Dc begins, it does not hold Dc up), and the move follows once Dc and the read
    are both done; in the timeline, each cycle's read began before its Dc ended."""
    motion, cameras = HeldReads(line.motion), Grabs(line.cameras)
    cycles: list[LoopCycle] = []
    # The frames' period known from the start: no frame taken for late (its read at the
    # end of the cycle before) before the loop has seen two.
    loop = DcWatched(motion, cameras, KIEL, WALL_CLOCK, LoopSettings(cycle_s=0.1),
                     on_cycle=cycles.append)
    motion.loop = cameras.loop = loop
    loop.run(cycles=5)
    assert len(cycles) == 5
    assert motion.held == [True] * 5
    for index in range(1, 6):
        spans = [s for s in loop.timeline if s.cycle == index]
        dc = next(s for s in spans if s.what == WORK)
        read = next(s for s in spans if s.what == READ)
        assert read.began_s < dc.ended_s
        moves = [s for s in spans if s.what == MOVE]
        assert all(m.began_s >= max(read.ended_s, dc.ended_s) for m in moves)


def test_a_stop_during_the_pipelined_loop_reaches_the_wire_at_once_and_the_axes_stop(line):
    """A stop as the daemon sends one (the job's cancel, then the controller's stop) in
    the third cycle, once that cycle's move is sent (on_cycle): the stop is on the wire within
    0.3 s, the loop ends (Cancelled) without one more move of the left camera, and the
    axes stop and stay stopped."""
    cancel = threading.Event()
    stopped: dict[str, float] = {}

    def stop() -> None:
        cancel.set()
        t0 = time.monotonic()
        stopped["count"] = line.server.line_count
        line.motion.stop()
        stopped["took_s"] = time.monotonic() - t0

    def on_cycle(cycle: LoopCycle) -> None:
        if cycle.index == 3:
            stopper = threading.Thread(target=stop)
            stopper.start()
            stopper.join(timeout=5.0)

    loop = VergenceLoop(line.motion, line.cameras, KIEL, WALL_CLOCK, cancel=cancel,
                        on_cycle=on_cycle)
    with pytest.raises(Cancelled):
        loop.run()
    assert stopped["took_s"] < 0.3, f"the stop took {stopped['took_s']:.3f} s"
    after = line.lines_since(stopped["count"])
    assert STOP_ALL in after
    last_moves = [i for i, cmd in enumerate(after) if cmd.startswith(b"#3J=")]
    assert not last_moves or max(last_moves) < after.index(STOP_ALL), after
    time.sleep(0.3)                   # the left camera's deceleration, with room
    assert line.moving() == []
    held = line.head.by_name["left_vergence"].actual
    time.sleep(0.3)
    assert line.head.by_name["left_vergence"].actual == pytest.approx(held, abs=1e-6)


def test_garbage_on_the_line_during_the_pipelined_loop_is_a_clear_error_and_stops_the_axes(
        line):
    """Every reply garbled from the exploration's first loop cycle on, once its move is
    sent (a line gone bad; the first, since a fixation that starts verged may converge
    in one or two cycles): the exploration ends on the driver's error, one line that says
    what was wrong, and the axes are stopped (the stop's own reply is garbled too, but the
    controller took it)."""
    def on_cycle(cycle: LoopCycle) -> None:
        if not line.server.faults.corrupt_rate:
            line.server.faults.corrupt_rate = 1.0
            marks.append(line.server.line_count)

    marks: list[int] = []
    explorer = Explorer(line.motion, line.cameras, KIEL, WALL_CLOCK,
                        ExploreSettings(azimuth=(-5.0, 5.0), elevation=(-5.0, 5.0)),
                        on_cycle=on_cycle)
    with pytest.raises((ProtocolError, HeadTimeoutError)) as caught:
        explorer.explore()
    # A garbled reply, or an ACK garbled away (a move's whole reply is its ACK).
    said = str(caught.value)
    assert re.fullmatch(r"non-ASCII bytes in reply \(raw=.*\)|no complete reply to "
                        r"'#3[^']*' within 1 s \(axis=left_vergence, raw=.*\)", said), said
    after = line.lines_since(marks[0])
    assert STOP_ALL in after
    assert not any(cmd.startswith(b"#3J=") for cmd in after[after.index(STOP_ALL):])
    time.sleep(0.3)
    assert line.moving() == []


def dc_threads() -> list[threading.Thread]:
    """The threads Dc may be measured on once the helper is free (5 s at most): the
    vision's helper, one for the process (made here if no map has made it yet), whatever
    runs the loop made and however they ended."""
    on_helper(lambda: None).result(timeout=5.0)
    return [t for t in threading.enumerate()
            if t.name.startswith(("headd-dc", "headd-vision"))]


class WhereDc(VergenceLoop):
    """The loop, noting the thread each Dc is measured on."""

    threads: set[threading.Thread] = set()

    def measure_centre(self, *args, **kwargs):
        WhereDc.threads.add(threading.current_thread())
        return super().measure_centre(*args, **kwargs)


def test_every_run_measures_dc_on_the_one_helper_thread(line):
    """Over the line, every run's Dc is measured on one thread, the vision's helper, not
    on a thread of each run's: each new thread took a malloc arena of its own, and a
    minute's soak (``headd bench soak``) grew the daemon by 47 MB where it had grown 1."""
    WhereDc.threads = set()
    for _ in range(4):
        WhereDc(line.motion, line.cameras, KIEL, WALL_CLOCK,
                LoopSettings(cycle_s=0.1)).run(cycles=3)
    (thread,) = WhereDc.threads
    assert thread is not threading.current_thread()
    assert thread in dc_threads() and len(dc_threads()) == 1


class FailingDc(VergenceLoop):
    """The loop, its Dc raising ``error`` from the third cycle's on."""

    def __init__(self, *args, error: BaseException, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.error, self.calls = error, 0

    def measure_centre(self, *args, **kwargs):
        self.calls += 1
        if self.calls >= 3:
            raise self.error
        return super().measure_centre(*args, **kwargs)


def refused_run(line: Line, loop: VergenceLoop) -> None:
    """``loop``'s run of 10 cycles, ended by the read its ``on_cycle`` has the controller
    refuse; the refusal undone afterwards."""
    try:
        with pytest.raises(RefusedQueryError):
            loop.run(cycles=10)
    finally:
        line.server.faults.error_code = None


def test_the_dc_thread_ends_with_each_run_however_the_run_ends(line):
    """Runs that end counted, on Dc's own error (raised where the loop is, not lost) and
    on a refused read while Dc is in flight: no run leaves a thread of its own (Dc is
    measured on the vision's one helper); the error raised is the one that happened."""
    before = dc_threads()
    settings = LoopSettings(cycle_s=0.1)
    for _ in range(3):
        VergenceLoop(line.motion, line.cameras, KIEL, WALL_CLOCK, settings).run(cycles=3)
        assert dc_threads() == before
    failing = FailingDc(line.motion, line.cameras, KIEL, WALL_CLOCK, settings,
                        error=RuntimeError("Dc broke"))
    with pytest.raises(RuntimeError, match="Dc broke"):
        failing.run(cycles=10)
    assert dc_threads() == before

    def refuse(cycle: LoopCycle) -> None:
        if cycle.index == 2:
            line.server.faults.error_code = 3
    refused_run(line, VergenceLoop(line.motion, line.cameras, KIEL, WALL_CLOCK, settings,
                                   on_cycle=refuse))
    assert dc_threads() == before


class NanFrames:
    """The cameras, the third pair's left image all NaN (float)."""

    def __init__(self, cameras: SimStereoCamera) -> None:
        self._cameras, self.grabs = cameras, 0

    def grab(self):
        frame = self._cameras.grab()
        self.grabs += 1
        if self.grabs == 3:
            left = np.full(frame.left.shape, np.nan, dtype=np.float32)
            frame = dataclasses.replace(frame, left=left)
        return frame

    def __getattr__(self, name):
        return getattr(self._cameras, name)


def test_a_nan_image_in_a_pipelined_cycle_is_a_clear_error_and_no_move_follows(line):
    """A NaN pair measured on the Dc thread while the read is on the line: the run ends on
    the vision's one-line error, with no move sent after that grab, and no thread of its
    own left."""
    before = dc_threads()
    sent: list[int] = []

    def on_cycle(cycle: LoopCycle) -> None:
        sent.append(line.server.line_count)
    loop = VergenceLoop(line.motion, NanFrames(line.cameras), KIEL, WALL_CLOCK,
                        LoopSettings(cycle_s=0.1), on_cycle=on_cycle)
    with pytest.raises(ValueError, match="NaN or infinite"):
        loop.run(cycles=10)
    assert len(sent) == 2
    after = line.lines_since(sent[-1])
    assert not any(cmd.startswith(b"#3J=") for cmd in after), after
    assert dc_threads() == before


class StoppedDuringDc(VergenceLoop):
    """The loop, a stop sent as the daemon sends one (the cancel, then the controller's
    stop, on a thread of its own) while its third cycle's Dc is measured, the read for it
    on the line: Dc ends only once the stop is on the wire."""

    def __init__(self, *args, line: Line, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.line, self.calls = line, 0
        self.stop_count: int | None = None

    def measure_centre(self, *args, **kwargs):
        self.calls += 1
        if self.calls == 3:
            def stop() -> None:
                self.cancel.set()
                self.line.motion.stop()
                self.stop_count = self.line.server.line_count
            stopper = threading.Thread(target=stop)
            stopper.start()
            stopper.join(timeout=5.0)
        return super().measure_centre(*args, **kwargs)


def test_a_stop_during_a_cycles_dc_is_not_undone_by_that_cycles_move(line):
    """The stop comes after the cycle has decided to measure and before its move: the move
    is looked at with the line held, finds the cancel and is not sent; the run ends
    Cancelled and the left camera is not moved after the stop."""
    loop = StoppedDuringDc(line.motion, line.cameras, KIEL, WALL_CLOCK,
                           LoopSettings(cycle_s=0.1), cancel=threading.Event(), line=line)
    with pytest.raises(Cancelled):
        loop.run(cycles=10)
    assert loop.stop_count is not None
    after = line.lines_since(loop.stop_count - 1)
    assert after[0] == STOP_ALL, after
    assert not any(cmd.startswith(b"#3J=") for cmd in after), after


class SlowDc(VergenceLoop):
    """The loop, its third cycle's Dc held until ``release`` (5 s at most): a slow Dc."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.release, self.calls, self.slow_done = threading.Event(), 0, False

    def measure_centre(self, *args, **kwargs):
        self.calls += 1
        found = super().measure_centre(*args, **kwargs)
        if self.calls == 3:
            self.release.wait(timeout=5.0)
            self.slow_done = True
        return found


def test_a_line_error_with_dc_in_flight_ends_the_run_before_that_dc_does(line):
    """The read refused while a (slow) Dc is measured: the run raises the refusal at once,
    so that its caller's stop goes out then, not once that Dc is done (which then ends
    on the helper, unused)."""
    def refuse(cycle: LoopCycle) -> None:
        if cycle.index == 2:
            line.server.faults.error_code = 3
    before = dc_threads()
    loop = SlowDc(line.motion, line.cameras, KIEL, WALL_CLOCK, LoopSettings(cycle_s=0.1),
                  on_cycle=refuse)
    try:
        with pytest.raises(RefusedQueryError):
            loop.run(cycles=10)
        assert loop.calls == 3 and not loop.slow_done
    finally:
        line.server.faults.error_code = None
        loop.release.set()
    assert dc_threads() == before


def test_a_dc_a_failed_run_left_in_flight_is_not_in_the_next_runs_timeline(line):
    """The slow Dc of a run the refused read ended finishes during the loop's next run:
    its span stays in the failed run's timeline, the next run's holds only its own."""
    def refuse(cycle: LoopCycle) -> None:
        if cycle.index == 2 and loop.calls < 3:
            line.server.faults.error_code = 3
    loop = SlowDc(line.motion, line.cameras, KIEL, WALL_CLOCK, LoopSettings(cycle_s=0.1),
                  on_cycle=refuse)
    refused_run(line, loop)
    failed = loop.timeline
    slow = not loop.slow_done                            # still in flight
    threading.Timer(0.2, loop.release.set).start()      # during the next run's cycles
    loop.run(cycles=8)
    assert slow and loop.slow_done
    assert [s.cycle for s in failed if s.what == WORK][-1] == 3
    works = [s for s in loop.timeline if s.what == WORK]
    assert len(works) == 2 * 8                  # Dc and the control law, each cycle
    assert all(w.began_s > failed[-1].began_s for w in works)


def test_a_cycle_reads_the_position_alone_and_the_full_state_each_tenth_of_a_second(line):
    """Over the line a cycle asks the left vergence axis for its position alone (``#3P``,
    9 bytes with its answer, where the full state ``#3PV?`` is about 30): at 38400 baud and
    60 fps the full state each cycle left too little of a frame period. The full state
    is still read at least every ``LoopSettings.state_s`` (0.1 s: every third cycle or
    sooner at 25 fps)."""
    count = line.server.line_count
    loop = VergenceLoop(line.motion, line.cameras, KIEL, WALL_CLOCK)
    loop.run(cycles=12)
    reads = [cmd for cmd in line.lines_since(count) if not cmd.startswith(b"#3J=")]
    assert reads[0] == b"#1PV?#2PV?#3PV?#4PV?"           # every axis, before the first cycle
    kinds = reads[1:]
    assert set(kinds) == {b"#3P", b"#3PV?"}, kinds
    full = [i for i, cmd in enumerate(kinds) if cmd == b"#3PV?"]
    # 0.1 s of 40 ms frames: a full read after at most two of positions alone.
    gaps = [b - a for a, b in zip([-1, *full], [*full, len(kinds)], strict=False)]
    assert max(gaps) <= 3, kinds
    assert kinds.count(b"#3P") > len(full), kinds


def test_an_amplifier_that_drops_out_during_the_loop_ends_it_within_the_bound(line):
    """The left camera's amplifier off in cycle 2 (its loop still closed: a move is not
    refused), as the controller's status says: the loop ends on a FaultError naming the
    axis at its next full read (at most 0.1 s and a cycle later: four cycles at 25 fps),
    and sends no move after that read."""
    faulted: dict[str, int] = {}

    def amplifier_off(cycle: LoopCycle) -> None:
        if cycle.index == 2:
            with line.head.lock:
                line.head.by_name["left_vergence"].amp_enabled = False
            faulted["count"] = line.server.line_count

    loop = VergenceLoop(line.motion, line.cameras, KIEL, WALL_CLOCK, on_cycle=amplifier_off)
    with pytest.raises(FaultError, match="left_vergence amplifier off") as err:
        loop.run(cycles=20)
    assert err.value.axis == "left_vergence"
    after = line.lines_since(faulted["count"])
    assert after[-1] == b"#3PV?", after             # the read that saw it, nothing after
    cycles = {s.cycle for s in loop.timeline}
    assert max(cycles) <= 2 + 4, sorted(cycles)
