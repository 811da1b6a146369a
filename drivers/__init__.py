"""The hardware abstraction of headd: the driver interface, the head model, backends.

``drivers`` imports neither ``headd`` nor ``sim``; backends are reached through
:mod:`drivers.registry` by name.
"""

from drivers.clock import WALL_CLOCK, Clock, WallClock
from drivers.errors import (FaultError, HeadError, HeadTimeoutError, LimitError,
                            NotAvailableError, NotConfiguredError, ProtocolError)
from drivers.interface import (AxisState, ControllerInfo, MotionController, StereoCamera,
                               StereoFrame)
from drivers.model import (AXIS_NAMES, KIEL, PRESETS, SEED001, AxisSpec, CameraSpec,
                           HeadGeometry, HeadModel)

__all__ = [
    "AXIS_NAMES", "KIEL", "PRESETS", "SEED001", "WALL_CLOCK", "AxisSpec", "AxisState",
    "CameraSpec", "Clock", "ControllerInfo", "FaultError", "HeadError", "HeadGeometry",
    "HeadModel", "HeadTimeoutError", "LimitError", "MotionController", "NotAvailableError",
    "NotConfiguredError", "ProtocolError", "StereoCamera", "StereoFrame", "WallClock",
]
