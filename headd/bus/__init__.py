"""headd on Zenoh: the one package that uses it.

:mod:`~headd.bus.messages` defines every message (docs/messages.md),
:mod:`~headd.bus.session` opens sessions, :mod:`~headd.bus.access` says who may do what,
:mod:`~headd.bus.service` is the daemon's side and :mod:`~headd.bus.client` a person's,
:mod:`~headd.bus.replies` the replies in a person's words.
"""

from headd.bus.client import Client
from headd.bus.service import Bus
from headd.bus.session import BusError, BusSettings

__all__ = ["Bus", "BusError", "BusSettings", "Client"]
