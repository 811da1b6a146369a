"""The closed loop on the simulated head: vergence and exploration."""

from __future__ import annotations

import math
import time

import pytest

from headd.depth import symmetric_angles
from headd.explorer import Explorer, ExploreSettings
from headd.simrig import SimRig


def converge_from_two_degrees_off(rig: SimRig, distance_mm: float):
    """The left camera 2 deg (about 25 px) off a fixation of the plane, then the loop:
    the depth point and the cycles it took."""
    a = symmetric_angles(distance_mm, rig.model.geometry.baseline_mm)
    rig.motion.move({"left_vergence": a - 2.0, "right_vergence": a})
    rig.motion.wait_in_position()
    explorer = Explorer(rig.motion, rig.cameras, rig.model, rig.clock, truth=rig.truth)
    fixation = explorer.converge()
    return (explorer.measure(0.0, fixation.cycles, fixation.joints, fixation.residual_px),
            fixation.cycles)


@pytest.mark.parametrize("distance", [900.0, 2000.0, 4500.0])
def test_vergence_converges_on_planes_at_several_distances(distance):
    rig = SimRig.build("plane", plane_distance_mm=distance)
    point, cycles = converge_from_two_degrees_off(rig, distance)
    assert cycles <= 12
    assert point.relative_error < 0.005
    assert point.azimuth_deg == pytest.approx(0.0, abs=0.2)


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


def test_lab_exploration_measures_the_room():
    """Done-when 1: at least 10 points, median relative error <= 1.5 %, none over 5 %;
    and every command the gaze and vergence made was inside the soft limits."""
    rig = SimRig.build("lab")
    motion = RecordingMotion(rig.motion)
    result = Explorer(motion, rig.cameras, rig.model, rig.clock, ExploreSettings(),
                      truth=rig.truth).explore()
    errors = sorted(p.relative_error for p in result.points)
    assert len(result.points) >= 10
    assert errors[len(errors) // 2] <= 0.015
    assert errors[-1] <= 0.05
    assert motion.targets
    for targets in motion.targets:
        for name, deg in targets.items():
            assert rig.model.axes[name].within_limits(deg), (name, deg)
    # The gaze candidates lie in the region (-55..50 deg) as the right camera sees them;
    # a point's azimuth is the cyclopean one, up to atan(B/2 / Z) further out.
    lo, hi = ExploreSettings().azimuth
    for p in result.points:
        parallax = math.degrees(math.atan2(rig.model.geometry.baseline_mm / 2, p.z_mm))
        assert lo - parallax - 0.5 <= p.azimuth_deg <= hi + parallax + 0.5, p.to_json()


def test_each_exploration_reports_its_own_cycles():
    """The daemon explores again and again with one explorer: each result counts the
    vergence cycles of that exploration only."""
    rig = SimRig.build("lab")
    seen: list = []
    explorer = Explorer(rig.motion, rig.cameras, rig.model, rig.clock,
                        ExploreSettings(azimuth=(-16.0, -6.0)),
                        on_cycle=seen.append)
    first = explorer.explore()
    ran_first = len(seen)
    second = explorer.explore()
    assert first.points and second.points
    assert first.cycles == ran_first > 0
    assert second.cycles == len(seen) - ran_first > 0
    assert sum(p.cycles for p in second.points) <= second.cycles


def test_textureless_scene_ends_with_a_clear_result():
    rig = SimRig.build("blank")
    t0 = time.monotonic()
    result = Explorer(rig.motion, rig.cameras, rig.model, rig.clock,
                      ExploreSettings(azimuth=(-20.0, 20.0))).explore()
    assert time.monotonic() - t0 < 60
    assert result.points == []
    assert result.outcome.startswith("nothing measurable")


def test_a_view_beyond_a_soft_limit_is_refused_in_the_one_message_before_moving():
    """Issue 30: the view's refusal quotes the driver's soft-limit check; nothing moves."""
    rig = SimRig.build("plane", plane_distance_mm=300.0)
    explorer = Explorer(rig.motion, rig.cameras, rig.model, rig.clock)
    before = rig.true_joints()
    from headd.explorer import FixationFailed
    with pytest.raises(FixationFailed) as err:
        explorer.look(95.0)
    assert str(err.value) == ("view at pan 95 deg: pan 95 deg is outside its soft limits "
                              "[-90, 90] deg")
    assert rig.true_joints() == before


def test_fixation_that_would_leave_the_limits_is_refused_before_moving():
    rig = SimRig.build("plane", plane_distance_mm=300.0)
    # A plane 30 cm away needs 22.6 deg of vergence each: allow only 10 deg.
    from dataclasses import replace
    model = rig.model.with_axes({**rig.model.axes, "left_vergence": replace(
        rig.model.axes["left_vergence"], max_deg=10.0)})
    explorer = Explorer(rig.motion, rig.cameras, model, rig.clock)
    rig.motion.move({"left_vergence": 5.0, "right_vergence": 22.6})
    rig.motion.wait_in_position()
    from headd.explorer import FixationFailed
    with pytest.raises(FixationFailed, match="soft limits"):
        explorer.converge()
    assert rig.true_joints()["left_vergence"] <= 10.0 + 1e-6


def test_the_loop_runs_unchanged_on_modbus_drives():
    """Done-when 3 of the Modbus issue: home, converge on a plane and explore a little of
    the lab with the Modbus driver talking to the simulated drives over 127.0.0.1 TCP."""
    from headd.drivers.modbus import ModbusController

    with SimRig.build("plane", plane_distance_mm=2000.0, motion="modbus") as rig:
        assert isinstance(rig.motion, ModbusController)
        assert all(s.homed for s in rig.motion.read_state().values())
        before = rig.server.request_count
        point, cycles = converge_from_two_degrees_off(rig, 2000.0)
        assert cycles <= 12
        assert point.relative_error < 0.005
        # Every cycle's state read and vergence step went over the wire.
        assert rig.server.request_count - before >= 8 * cycles

    with SimRig.build("lab", motion="modbus") as rig:
        result = Explorer(rig.motion, rig.cameras, rig.model, rig.clock,
                          ExploreSettings(azimuth=(-16.0, -6.0)), truth=rig.truth).explore()
        assert result.points, result.outcome
        assert max(p.relative_error for p in result.points) <= 0.05


class FaultOnFirstMove(RecordingMotion):
    """Passes every call through; just before the first move, ``fault`` happens."""

    def __init__(self, motion, fault):
        super().__init__(motion)
        self._fault = fault

    def move(self, targets, **kwargs):
        if not self.targets:
            self._fault()
        return super().move(targets, **kwargs)


def test_a_link_lost_while_exploring_ends_the_exploration_at_once():
    """Not one view after another failing: nothing the controller says can be trusted."""
    from headd.drivers.errors import HeadTimeoutError
    from headd.sim.faults import answer_fault_line

    with SimRig.build("lab", motion="modbus") as rig:
        motion = FaultOnFirstMove(rig.motion,
                                  lambda: answer_fault_line(rig.server, "disconnect 60"))
        explorer = Explorer(motion, rig.cameras, rig.model, rig.clock,
                            ExploreSettings(azimuth=(-40.0, 40.0)), truth=rig.truth)
        with pytest.raises(HeadTimeoutError, match="gateway"):
            explorer.explore()
        assert len(motion.targets) == 1              # no other view was tried
