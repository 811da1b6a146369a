"""What the daemon itself does to the axes, from any of its parts: stop them where it can,
home them, refuse what needs a homed head."""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Any

from headd.bus.messages import CommandError
from headd.drivers.errors import HeadError, is_link_error
from headd.drivers.interface import MotionController
from headd.explorer import Cancelled

if TYPE_CHECKING:
    from headd.daemon.state import DaemonState

log = logging.getLogger(__name__)


def safe_stop(motion: MotionController | None) -> None:
    """Stop the axes; a controller that cannot take it is logged, not raised."""
    try:
        assert motion is not None
        motion.stop()
    except HeadError as err:
        log.error("could not stop the axes: %s", err)


def require_homed(motion: MotionController, kind: str) -> None:
    """Refuse ``kind`` before anything is sent while an axis is not homed."""
    unhomed = motion.needs_homing
    if unhomed:
        raise CommandError(f"{kind}: {', '.join(unhomed)} not homed (the controller was "
                           "reset, or a stop ended its homing); send home first")


def home(state: DaemonState, timeout_s: float = 60.0) -> dict[str, Any]:
    """Home every axis and wait, giving up at once on ``stop`` or shutdown (the caller
    stops the axes: a failed job, or the daemon's own stop)."""
    motion = state.motion
    assert motion is not None

    def check() -> None:
        state.beat()
        if state.cancel.is_set() or state.stopping.is_set():
            raise Cancelled("homing stopped")

    check()                              # a stop already sent: no HM at all
    t0 = state.clock.monotonic()
    log.info("homing %s", ", ".join(motion.model.axes))
    send_home(motion)
    # A homing that ends otherwise is said by the one who asked for it (the start, a
    # home job, a recovery), with what it does next.
    homed = motion.wait_homed(timeout_s=timeout_s, check=check)
    log.info("homed in %.2f s", state.clock.monotonic() - t0)
    return homed


def send_home(motion: MotionController, attempts: int = 3) -> None:
    """Start homing. HM is not repeated blindly (the controller refuses it while an
    axis homes): after a lost request or reply, it is sent again only to the axes
    that are neither homing nor homed."""
    axes: list[str] | None = None
    for attempt in range(attempts):
        try:
            motion.home(axes)
            return
        except HeadError as err:
            if not is_link_error(err) or attempt == attempts - 1:
                raise
            log.warning("home: %s; looking at what the axes do", err)
            states = motion.read_state()
            axes = [n for n, st in states.items() if not st.homed and st.in_position]
            if not axes:
                return
