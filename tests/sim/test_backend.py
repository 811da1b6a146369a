"""The in-process ``sim`` backend: the driver interface directly on the simulated head."""

from __future__ import annotations

import pytest

from headd.drivers.errors import FaultError
from headd.drivers.model import KIEL
from headd.sim.backend import SimController
from headd.sim.clock import SimClock
from headd.sim.mechanics import SimHead


def test_an_open_loop_axis_with_its_amplifier_on_is_not_enabled():
    """As the trc driver reads it: not enabled, a wait fails at once, and close leaves
    the axis as it is (a stop would close its loop)."""
    clock = SimClock()
    head = SimHead(KIEL, clock)
    ctl = SimController(KIEL, clock=clock, head=head)
    ctl.open()
    ctl.activate()
    ctl.home()
    ctl.wait_homed(timeout_s=30.0)
    tilt = head.by_name["tilt"]
    tilt.open_loop = True                  # the amplifier stays on
    state = ctl.read_state()["tilt"]
    assert not state.enabled and not state.in_position
    with pytest.raises(FaultError, match="move of tilt failed: amplifier off"):
        ctl.wait_in_position(["tilt"], timeout_s=1.0)
    ctl.close()
    assert tilt.open_loop and tilt.amp_enabled
