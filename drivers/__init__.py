"""The hardware abstraction of headd: the driver interface, the head model, backends.

Installed as ``headd.drivers``. It imports nothing else of headd: the simulator and the
daemon build on it, never the other way round; the backends are named in
:mod:`headd.backends`.
"""

from headd.drivers.clock import WALL_CLOCK, Clock, WallClock
from headd.drivers.errors import (
                            FaultError,
                            HeadError,
                            HeadTimeoutError,
                            LimitError,
                            NotAvailableError,
                            NotConfiguredError,
                            ProtocolError,
)
from headd.drivers.interface import (
                            AxisState,
                            ControllerInfo,
                            MotionController,
                            StereoCamera,
                            StereoFrame,
)
from headd.drivers.model import (
                            AXIS_NAMES,
                            HEAD_MODELS,
                            HUMANOID,
                            KIEL,
                            AxisSpec,
                            CameraSpec,
                            HeadGeometry,
                            HeadModel,
                            head_model,
)

__all__ = [
    "AXIS_NAMES", "HEAD_MODELS", "HUMANOID", "KIEL", "WALL_CLOCK", "AxisSpec", "AxisState",
    "CameraSpec", "Clock", "ControllerInfo", "FaultError", "HeadError", "HeadGeometry",
    "HeadModel", "HeadTimeoutError", "LimitError", "MotionController", "NotAvailableError",
    "NotConfiguredError", "ProtocolError", "StereoCamera", "StereoFrame", "WallClock",
    "head_model",
]
