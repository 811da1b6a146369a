"""The in-process ``sim`` backend: the driver interface directly on :class:`SimHead`.

No wire in between, so it runs on lockstep simulated time for experiments and
tests; the protocol servers drive the very same model for the real drivers.
"""

from __future__ import annotations

from collections.abc import Callable

from drivers import pmac
from drivers.clock import WALL_CLOCK, Clock
from drivers.errors import HeadError, ProtocolError
from drivers.interface import AxisState, ControllerInfo, MotionController
from drivers.model import AxisSpec, HeadModel
from sim.mechanics import SimAxis, SimCommandError, SimHead


class SimController(MotionController):
    backend_name = "sim"

    def __init__(self, model: HeadModel, *, clock: Clock = WALL_CLOCK,
                 head: SimHead | None = None, **_ignored: object) -> None:
        super().__init__(model, clock=clock)
        self.head = head if head is not None else SimHead(model, clock)

    def _open_device(self) -> ControllerInfo:
        return ControllerInfo(backend="sim", model="simulated head", version="1",
                              extra={"head_model": self.model.name})

    def _close_device(self) -> None:
        pass

    def _command(self, spec: AxisSpec, action: Callable[[SimAxis], None]) -> None:
        with self.head.lock:
            self.head.update()
            try:
                action(self.head.axis(spec.motor))
            except SimCommandError as err:
                cls: type[HeadError] = pmac.ERROR_CLASS.get(err.code, ProtocolError)
                raise cls(f"{spec.name}: {pmac.ERROR_TEXT.get(err.code, 'refused')}",
                          axis=spec.name, code=err.code) from err

    def _read_states(self) -> dict[str, AxisState]:
        with self.head.lock:
            self.head.update()
            states = {}
            for spec in self.model.axes.values():
                axis = self.head.axis(spec.motor)
                reason = None
                if axis.fatal_following_error:
                    reason = "fatal following error"
                elif axis.negative_limit or axis.positive_limit:
                    reason = "limit switch"
                states[spec.name] = AxisState(
                    position_deg=spec.to_deg(axis.reported_counts),
                    velocity_deg_s=spec.to_deg(axis.velocity_counts_ms * 1e3),
                    in_position=axis.in_position, homed=axis.homed,
                    enabled=axis.amp_enabled and not axis.open_loop,
                    negative_limit=axis.negative_limit, positive_limit=axis.positive_limit,
                    fault=axis.fatal_following_error, fault_reason=reason)
            return states

    def _move_absolute(self, targets: dict[AxisSpec, float]) -> None:
        for spec, deg in targets.items():
            self._command(spec, lambda a, c=spec.to_counts(deg), m=spec.motor: a.jog_to(c, m))

    def _move_relative(self, deltas: dict[AxisSpec, float]) -> None:
        for spec, deg in deltas.items():
            self._command(spec, lambda a, c=spec.to_counts(deg), m=spec.motor: a.jog_by(c, m))

    def _set_speeds(self, speeds: dict[AxisSpec, float]) -> None:
        for spec, v in speeds.items():
            self._command(spec, lambda a, c=spec.to_counts(v) / 1e3: setattr(a, "jog_speed", c))

    def _set_accelerations(self, accels: dict[AxisSpec, float]) -> None:
        for spec, v in accels.items():
            self._command(spec, lambda a, c=spec.to_counts(v) / 1e6: setattr(a, "jog_accel", c))

    def _home_axes(self, axes: list[AxisSpec]) -> None:
        for spec in axes:
            self._command(spec, lambda a, m=spec.motor: a.home(m))

    def _stop_axes(self, axes: list[AxisSpec]) -> None:
        for spec in axes:
            self._command(spec, SimAxis.jog_stop)

    def _kill_axes(self, axes: list[AxisSpec]) -> None:
        for spec in axes:
            self._command(spec, SimAxis.kill)
