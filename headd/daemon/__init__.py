"""``headd run``: the daemon, one concern a module.

:mod:`~headd.daemon.core` composes the parts and holds the start and the stop;
:mod:`~headd.daemon.state` is what the daemon's threads share (the mode, in
:mod:`~headd.daemon.mode`, changed one way); :mod:`~headd.daemon.commands` handles each
command, :mod:`~headd.daemon.jobs` runs the jobs they make, :mod:`~headd.daemon.axes` stops
and homes; :mod:`~headd.daemon.recovery` puts faults right, :mod:`~headd.daemon.supervision`
watches the control thread and feeds systemd's watchdog; :mod:`~headd.daemon.publishing`
sends the state, the depth points and the map; :mod:`~headd.daemon.signals` is how
``headd run`` takes signals. The parts are given what they need and never import the core.
"""

from headd.daemon.core import Daemon, bus_failure
from headd.daemon.mode import Mode
from headd.daemon.recovery import fault_reason
from headd.daemon.state import Fault, RecoveryStats

__all__ = ["Daemon", "Fault", "Mode", "RecoveryStats", "bus_failure", "fault_reason"]
