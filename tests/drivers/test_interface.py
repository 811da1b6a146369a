"""The driver interface's own bookkeeping, on the in-process simulated controller."""

from __future__ import annotations

import pytest

from drivers.model import KIEL
from sim.backend import SimController
from sim.clock import SimClock
from sim.mechanics import SimHead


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
