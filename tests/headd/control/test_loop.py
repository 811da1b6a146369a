"""The one vergence loop (headd/control/loop.py) on the simulated head."""

from __future__ import annotations

import ast
import pathlib
import threading

import cv2
import numpy as np
import pytest

from headd.control import Cancelled, FixationFailed, LoopCycle, LoopSettings, VergenceLoop
from headd.depth import symmetric_angles
from headd.sim.scene import Scene, Surface, pink_noise
from headd.simrig import SimRig
from headd.vision import center_disparity

ROOT = pathlib.Path(__file__).resolve().parents[3]


class RecordingMotion:
    """Passes every call through and records every move's targets."""

    def __init__(self, motion):
        self._motion = motion
        self.targets: list[dict[str, float]] = []

    def move(self, targets, **kwargs):
        self.targets.append(dict(targets))
        return self._motion.move(targets, **kwargs)

    def __getattr__(self, name):
        return getattr(self._motion, name)


@pytest.fixture
def rig():
    """A plane 2 m away, the right camera on it, the left one 2 deg (about 25 px) off."""
    with SimRig.build("plane", plane_distance_mm=2000.0) as rig:
        a = symmetric_angles(2000.0, rig.model.geometry.baseline_mm)
        rig.motion.move({"left_vergence": a - 2.0, "right_vergence": a})
        rig.motion.wait_in_position()
        yield rig


def loop_on(rig: SimRig, cycles: list[LoopCycle], **kwargs) -> VergenceLoop:
    return VergenceLoop(kwargs.pop("motion", rig.motion), rig.cameras, rig.model, rig.clock,
                        kwargs.pop("settings", LoopSettings()), on_cycle=cycles.append,
                        **kwargs)


def test_the_loop_converges_coarse_to_fine_and_returns_the_converged_cycle(rig):
    cycles: list[LoopCycle] = []
    loop = loop_on(rig, cycles)
    t0 = rig.clock.monotonic()
    result = loop.run()
    assert result.cycles == len(cycles) == result.converged_at <= 12
    assert [c.index for c in cycles] == list(range(1, result.cycles + 1))
    levels = [c.step.level for c in cycles]
    assert levels[0] == loop.coarsest_level and levels[-1] == 0
    assert levels == sorted(levels, reverse=True)
    assert cycles[-1].step.converged and not any(c.step.converged for c in cycles[:-1])
    # The converged cycle's pair and encoder angles, and its Dc as the residual.
    assert result.frame.sequence == result.cycles          # no grab but the loop's
    assert result.joints == cycles[-1].joints
    assert result.residual_px == cycles[-1].step.dc_px
    assert abs(result.residual_px) < loop.converge_px
    # The grab paced it: one cycle a frame of the 25 fps cameras, none skipped, and no
    # wait after the last (the ideal unit delivers a frame as it is exposed).
    stamps = [c.exposure_s for c in cycles]
    assert t0 <= stamps[0] < t0 + 0.04
    periods = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
    assert periods == pytest.approx([0.04] * (len(stamps) - 1))
    assert rig.clock.monotonic() == pytest.approx(stamps[-1])
    assert all(c.work_s > 0 for c in cycles)


def test_a_fixed_number_of_cycles_runs_on_past_convergence(rig):
    cycles: list[LoopCycle] = []
    t0 = rig.clock.monotonic()
    result = loop_on(rig, cycles).run(cycles=14)
    assert result.cycles == len(cycles) == 14
    assert result.converged_at is not None and result.converged_at < 14
    stamps = [c.exposure_s for c in cycles]
    assert t0 <= stamps[0] < t0 + 0.04 and rig.clock.monotonic() == pytest.approx(stamps[-1])
    assert stamps[-1] - stamps[0] == pytest.approx(0.04 * 13)      # 14 frames in a row
    assert abs(cycles[-1].step.dc_px) < 0.5


def test_disturb_is_what_the_controller_is_given(rig):
    cycles: list[LoopCycle] = []
    measured: list[float] = []

    def halve(dc: float) -> float:
        measured.append(dc)
        return 0.5 * dc

    loop_on(rig, cycles, disturb=halve).run(cycles=4)
    assert [c.step.dc_px for c in cycles] == [0.5 * dc for dc in measured]
    assert abs(measured[0]) > 20                 # it did start 25 px off


@pytest.mark.parametrize("fixed", [None, 6])
def test_a_step_beyond_the_soft_limits_is_refused_never_clipped(rig, fixed):
    """A measurement that asks for more than the left axis may turn fails the fixation,
    whether the loop converges or runs a fixed number of cycles; nothing beyond the
    limits is commanded, and the axis stays where it was."""
    motion = RecordingMotion(rig.motion)
    left = rig.model.axes["left_vergence"]
    before = rig.true_joints()["left_vergence"]
    # 8000 px at f = 702 px: 85 deg, beyond the axis's 45 deg.
    loop = loop_on(rig, [], motion=motion, disturb=lambda dc: dc + 8000.0)
    with pytest.raises(FixationFailed, match=r"^vergence step: left_vergence \d+\.\d+ deg is "
                       r"outside its soft limits \[-30, 45\] deg$"):
        loop.run(cycles=fixed)
    assert motion.targets == []
    assert left.within_limits(rig.true_joints()["left_vergence"])
    assert rig.true_joints()["left_vergence"] == pytest.approx(before, abs=1e-6)


def test_a_cancel_stops_the_loop_before_its_next_grab(rig):
    cancel = threading.Event()
    cycles: list[LoopCycle] = []

    def on_cycle(cycle: LoopCycle) -> None:
        cycles.append(cycle)
        if cycle.index == 2:
            cancel.set()

    loop = VergenceLoop(rig.motion, rig.cameras, rig.model, rig.clock, cancel=cancel,
                        on_cycle=on_cycle)
    with pytest.raises(Cancelled):
        loop.run()
    assert len(cycles) == 2
    assert rig.cameras.grab().sequence == 3           # two grabs by the loop, then this one


def test_nothing_confident_fails_after_the_blind_cycles():
    with SimRig.build("blank") as rig:
        cycles: list[LoopCycle] = []
        with pytest.raises(FixationFailed, match="nothing confident at the centre for 8"):
            loop_on(rig, cycles).run()
    assert len(cycles) == 8
    assert all(c.step.dc_px is None and c.step.delta_deg == 0.0 for c in cycles)


def test_a_start_level_starts_there():
    """Cameras known to be nearly verged (1 deg, 12 px, off) start at level 2 (+-12 px)."""
    with SimRig.build("plane", plane_distance_mm=2000.0) as rig:
        a = symmetric_angles(2000.0, rig.model.geometry.baseline_mm)
        rig.motion.move({"left_vergence": a - 1.0, "right_vergence": a})
        rig.motion.wait_in_position()
        cycles: list[LoopCycle] = []
        result = loop_on(rig, cycles).run(start_level=2)
    assert [c.step.level for c in cycles][:2] == [2, 2] and cycles[-1].step.level == 0
    assert result.cycles < 8 and abs(result.residual_px) < 0.25


def coarse_centre_plane(distance_mm: float = 2000.0) -> Scene:
    """A plane of fine noise whose centre (300 mm across) is textured at a coarse scale
    only (noise blurred by 20 texels, 14 px): levels 0 and 1 see nothing confident there
    (at level 0 not even the dense map's plane), level 2 sees it (a flat-looking patch
    of a real photograph)."""
    rng = np.random.default_rng(0)
    n, texel = 2000, 2.0
    fine = 128 + 50 * pink_noise(n, n, rng)
    coarse = cv2.GaussianBlur(rng.normal(0, 1, (n, n)).astype(np.float32), (0, 0), 20.0)
    coarse = 128 + 30 * coarse / coarse.std()
    rows, cols = np.mgrid[:n, :n]
    centre = (rows - n / 2) ** 2 + (cols - n / 2) ** 2 < 150 ** 2
    texture = np.clip(np.where(centre, coarse, fine), 0, 255).astype(np.uint8)
    half = n * texel / 2
    return Scene("coarse centre", [Surface("plane", np.array([-half, half, distance_mm]),
                                           np.array([1.0, 0, 0]), np.array([0, -1.0, 0]),
                                           2 * half, 2 * half, texture, texel)])


def test_a_centre_blind_at_the_finest_level_converges_at_the_next():
    """The centre has nothing to measure at levels 0 and 1 but is measured at level 2:
    the loop converges there (it used to climb back and fail, 'the levels disagree', on
    a fixation that was already right)."""
    with SimRig.build(coarse_centre_plane()) as rig:
        a = symmetric_angles(2000.0, rig.model.geometry.baseline_mm)
        rig.motion.move({"left_vergence": a, "right_vergence": a})
        rig.motion.wait_in_position()
        verged = rig.cameras.grab()
        assert center_disparity(verged.left, verged.right, 0, window=7) is None
        assert center_disparity(verged.left, verged.right, 1, window=7) is None
        assert center_disparity(verged.left, verged.right, 2, window=7) is not None
        rig.motion.move({"left_vergence": a - 2.0})
        rig.motion.wait_in_position()
        cycles: list[LoopCycle] = []
        result = loop_on(rig, cycles).run()
        assert result.converged_at == result.cycles <= 12
        assert cycles[-1].step.level == 2 and cycles[-1].step.converged
        assert abs(rig.cameras.true_centre_disparity(rig.true_joints())) < 0.25
        assert abs(result.residual_px) < 0.25


def test_with_no_blind_levels_the_finest_level_must_see_the_centre():
    """``blind_levels`` 0: the paper's rule, convergence at the finest level only."""
    with SimRig.build(coarse_centre_plane()) as rig:
        a = symmetric_angles(2000.0, rig.model.geometry.baseline_mm)
        rig.motion.move({"left_vergence": a - 2.0, "right_vergence": a})
        rig.motion.wait_in_position()
        with pytest.raises(FixationFailed):
            loop_on(rig, [], settings=LoopSettings(blind_levels=0)).run()


def constructs_a_vergence_controller(source: str) -> bool:
    return any(isinstance(node, ast.Call) and (
        getattr(node.func, "id", None) == "VergenceController"
        or getattr(node.func, "attr", None) == "VergenceController")
        for node in ast.walk(ast.parse(source)))


def test_the_vergence_loop_is_written_once():
    """Only the loop steps a VergenceController: the explorer, the step response and the
    loop bench run it, so what the tests check is what the daemon runs."""
    assert constructs_a_vergence_controller("vc = control.VergenceController(g, 700.0)")
    makers = sorted(str(p.relative_to(ROOT)) for folder in ("headd", "drivers", "sim")
                    for p in (ROOT / folder).rglob("*.py")
                    if constructs_a_vergence_controller(p.read_text()))
    assert makers == ["headd/control/loop.py"]


class Recording:
    """Passes every call through; records the grabs, reads and moves in order."""

    def __init__(self, inner, events: list[str], methods: tuple[str, ...]):
        self._inner = inner
        self._events = events
        for name in methods:
            setattr(self, name, self._recorded(name))

    def _recorded(self, name):
        def call(*args, **kwargs):
            what = name if not args else f"{name} {','.join(map(str, args[0]))}"
            self._events.append(what if name != "grab" else "grab")
            return getattr(self._inner, name)(*args, **kwargs)
        return call

    def __getattr__(self, name):
        return getattr(self._inner, name)


@pytest.mark.parametrize("unit", [0, 2])
def test_one_cycle_a_frame_reading_and_commanding_only_the_left_vergence(unit):
    """Paced by the 25 fps cameras on the lockstep clock: every cycle takes the next frame
    (none skipped), reads the left vergence axis once and commands it once; pan, tilt and
    the right camera are read once, before the first cycle. A unit's frames arrive a
    period or more after their exposure, so the axis is read at the end of each cycle
    (bracketing the next exposure), never between the grab and the command; the ideal
    head's arrive as they are exposed, and the axis is read after the grab."""
    with SimRig.build("plane", plane_distance_mm=2000.0, unit=unit) as rig:
        a = symmetric_angles(2000.0, rig.model.geometry.baseline_mm)
        rig.motion.move({"left_vergence": a - 2.0, "right_vergence": a})
        rig.motion.wait_in_position()
        events: list[str] = []
        motion = Recording(rig.motion, events, ("read_state", "read_axes", "read_positions",
                                                "move"))
        cameras = Recording(rig.cameras, events, ("grab",))
        cycles: list[LoopCycle] = []
        VergenceLoop(motion, cameras, rig.model, rig.clock,
                     on_cycle=cycles.append).run(cycles=10)
    assert events[0] == "read_state" and events.count("read_state") == 1
    stamps = [c.exposure_s for c in cycles]
    periods = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
    assert periods == pytest.approx([0.04] * 9)                   # no frame skipped
    # A cycle reads the axis's position alone, its full state 0.1 s after the last.
    full = [i for i, e in enumerate(events) if e.startswith("read_axes")]
    assert full and len(full) < events.count("read_positions left_vergence")
    per_cycle = " ".join(events[1:]).replace("read_positions", "read_axes").split("grab")[1:]
    assert len(per_cycle) == 10
    for i, cycle in enumerate(per_cycle):
        words = cycle.split()
        assert set(words) <= {"read_axes", "left_vergence", "move"}
        assert words.count("read_axes") <= 1 + (i == 0) and words.count("move") <= 1
        if unit:
            # Never a read between the grab and the command (bar the first cycle's, whose
            # exposure came after the one read before the loop).
            assert i == 0 or words[:1] != ["read_axes"] or "move" not in words
        else:
            assert words[:2] == ["read_axes", "left_vergence"]
