"""The driver interface's own bookkeeping, on the in-process simulated controller."""

from __future__ import annotations

import pytest

from headd.drivers.errors import ImplausibleStateError
from headd.drivers.model import KIEL
from headd.sim.backend import SimController
from headd.sim.clock import SimClock
from headd.sim.mechanics import SimHead


class Stop(Exception):
    pass


def test_a_reset_after_a_homing_whose_wait_was_cancelled_is_still_noticed():
    clock = SimClock()
    head = SimHead(KIEL, clock, power_on_deg={"pan": 5.0})
    ctl = SimController(KIEL, clock=clock, head=head)
    ctl.open()
    ctl.activate()
    ctl.home()

    def cancel() -> None:
        raise Stop

    with pytest.raises(Stop):
        ctl.wait_homed(timeout_s=30.0, check=cancel)      # the wait is given up at once...
    clock.advance(30.0)                                   # ...but the homing completes
    assert all(s.homed for s in ctl.read_state().values())
    head.reset()                                          # later, the controller resets
    ctl.read_state()
    assert ctl.resets_detected == 1


def _homed_sim(margin: float = 5.0, power_on: dict | None = None
               ) -> tuple[SimController, SimHead, SimClock]:
    clock = SimClock()
    head = SimHead(KIEL, clock, power_on_deg=power_on or {})
    ctl = SimController(KIEL, clock=clock, head=head, position_margin_deg=margin)
    ctl.open()
    ctl.activate()
    ctl.home()
    ctl.wait_homed(timeout_s=30.0)
    return ctl, head, clock


def test_a_position_beyond_the_soft_limits_and_margin_is_refused_and_not_kept():
    ctl, head, clock = _homed_sim(margin=3.0)
    tilt = head.by_name["tilt"]
    good = ctl.read_state()
    tilt.offset = -47.5 * 200          # the encoder says 47.5 deg: 2.5 past, within 3
    clock.advance(1.0)
    assert ctl.read_state()["tilt"].position_deg == pytest.approx(47.5)
    tilt.offset = -48.5 * 200
    clock.advance(1.0)
    with pytest.raises(ImplausibleStateError, match=r"tilt reads 48\.500 deg, more than "
                       r"motion\.position_margin_deg = 3 deg beyond its soft limits \[-45, 45\]"):
        ctl.read_state()
    assert ctl.last_state["tilt"].position_deg == pytest.approx(47.5)   # the last good one
    assert ctl.last_state["pan"] == good["pan"]


def test_a_jump_faster_than_the_axis_moves_is_refused_until_the_reads_agree_again():
    ctl, head, clock = _homed_sim()
    pan = head.by_name["pan"]
    ctl.read_state()
    clock.advance(0.01)
    pan.offset = -20.0 * 200           # 20 deg in 10 ms: pan moves at most 90 deg/s
    with pytest.raises(ImplausibleStateError, match=r"pan reads 20\.000 deg, 20\.000 deg from "
                       r"0\.000 deg read 0\.010 s before: faster than its 90 deg/s"):
        ctl.read_state()
    assert ctl.last_state["pan"].position_deg == 0.0
    clock.advance(0.2)                 # 1.25 x 90 deg/s x 0.21 s + 5 deg > 20 deg
    assert ctl.read_state()["pan"].position_deg == pytest.approx(20.0)


def test_homing_and_resets_move_the_reported_zero_without_a_fault():
    # Powered up 80 deg off the switch: it reads 0, then -80 while it homes, then 0 homed.
    ctl, head, clock = _homed_sim(power_on={"pan": 80.0, "tilt": -40.0})
    assert all(s.homed for s in ctl.read_state().values())
    ctl.move({"pan": 60.0})
    ctl.wait_in_position(["pan"], timeout_s=10.0)
    head.reset()                       # reads 0 at once, 60 deg from the last read
    assert ctl.read_state()["pan"].position_deg == 0.0
    # Not homed, a reading counts from power-up: anywhere within the travel is possible.
    pan = head.by_name["pan"]
    pan.offset = pan.actual + 175.0 * 200
    clock.advance(0.001)
    assert ctl.read_state()["pan"].position_deg == pytest.approx(-175.0)
    pan.offset = pan.actual + 195.0 * 200    # more than 180 deg travel and twice 5 deg
    with pytest.raises(ImplausibleStateError, match="not homed"):
        ctl.read_state()
