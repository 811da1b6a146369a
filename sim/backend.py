"""The in-process ``sim`` backends: the driver interface directly on :class:`SimHead`,
and cameras that render a scene from its true joint angles.

No wire in between, so it runs on lockstep simulated time for experiments and
tests; the protocol servers drive the very same model for the real drivers.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

from headd.drivers import pmac
from headd.drivers.clock import WALL_CLOCK, Clock
from headd.drivers.errors import HeadError, NotConfiguredError, ProtocolError
from headd.drivers.interface import (
    AxisState,
    ControllerInfo,
    MotionController,
    StereoCamera,
    StereoFrame,
    fault_reason,
)
from headd.drivers.kinematics import camera_poses
from headd.drivers.model import DEFAULT_POSITION_MARGIN_DEG, AxisSpec, HeadModel
from headd.sim.mechanics import SimAxis, SimCommandError, SimHead
from headd.sim.render import Renderer
from headd.sim.scene import Scene


class SimController(MotionController):
    backend_name = "sim"

    def __init__(self, model: HeadModel, *, clock: Clock = WALL_CLOCK,
                 head: SimHead | None = None,
                 position_margin_deg: float = DEFAULT_POSITION_MARGIN_DEG,
                 **_ignored: object) -> None:
        super().__init__(model, clock=clock, position_margin_deg=position_margin_deg)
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
                reason = fault_reason(axis.fatal_following_error, axis.negative_limit,
                                      axis.positive_limit)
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
            counts = spec.to_counts(deg)
            self._command(spec, lambda a, c=counts, m=spec.motor: a.jog_to(c, m))

    def _set_speeds(self, speeds: dict[AxisSpec, float]) -> None:
        for spec, v in speeds.items():
            per_ms = abs(spec.to_counts(v)) / 1e3
            self._command(spec, lambda a, c=per_ms: setattr(a, "jog_speed", c))

    def _set_accelerations(self, accels: dict[AxisSpec, float]) -> None:
        for spec, v in accels.items():
            per_ms2 = abs(spec.to_counts(v)) / 1e6
            self._command(spec, lambda a, c=per_ms2: setattr(a, "jog_accel", c))

    def _home_axes(self, axes: list[AxisSpec]) -> None:
        for spec in axes:
            self._command(spec, lambda a, m=spec.motor: a.home(m))

    def _stop_axes(self, axes: list[AxisSpec]) -> None:
        for spec in axes:
            self._command(spec, SimAxis.jog_stop)

    def _kill_axes(self, axes: list[AxisSpec]) -> None:
        for spec in axes:
            self._command(spec, SimAxis.kill)


class SimStereoCamera(StereoCamera):
    """Two pinhole cameras rendered from the simulated head's true joint angles (the axes'
    actual positions, not the commanded ones) at the moment of the grab."""

    backend_name = "sim"

    def __init__(self, model: HeadModel, head: SimHead, scene: Scene, *,
                 clock: Clock = WALL_CLOCK, noise_sigma: float = 0.0, blur_sigma: float = 0.0,
                 seed: int = 0, colour: bool = False) -> None:
        if model.camera.width < 16 or model.camera.height < 15:
            raise ValueError("camera too small to render")
        self.model = model
        self.head = head
        self.clock = clock
        self.noise_sigma = noise_sigma
        self.blur_sigma = blur_sigma
        self._colour = colour
        self.show(scene)
        self._rng = np.random.default_rng(seed)
        self._sequence = 0
        self._open = False

    def show(self, scene: Scene) -> None:
        """Look at ``scene`` from now on (the world changed in front of the head)."""
        self.scene = scene
        self.renderer = Renderer(scene, self.model.camera)
        self.colour = self._colour and scene.colour     # BGR frames; grey otherwise

    def open(self) -> None:
        self._open = True

    def close(self) -> None:
        self._open = False

    def render(self, joints: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
        """The pair seen at ``joints`` (no noise): for experiments and ground truth."""
        left_pose, right_pose = camera_poses(self.model, joints)
        pair = self.renderer.render(left_pose), self.renderer.render(right_pose)
        if self.scene.colour and not self.colour:
            return tuple(cv2.cvtColor(im, cv2.COLOR_BGR2GRAY) for im in pair)  # type: ignore
        return pair

    def truth(self, joints: dict[str, float]) -> float | None:
        """The true distance from the cyclopean point of the scene point on the right
        camera's optical axis at these joint angles (what a fixation should measure)."""
        _, right = camera_poses(self.model, joints)
        hit = self.scene.ray_distance(right.centre, right.axis)
        if hit is None:
            return None
        return float(np.linalg.norm(right.centre + hit[0] * right.axis))

    def grab(self) -> StereoFrame:
        if not self._open:
            raise NotConfiguredError("sim camera is not open")
        t = self.clock.monotonic()
        left, right = self.render(self.head.joint_angles_deg())
        left, right = self._degrade(left), self._degrade(right)
        self._sequence += 1
        return StereoFrame(left, right, t, t, self._sequence)

    def _degrade(self, image: np.ndarray) -> np.ndarray:
        if self.blur_sigma <= 0 and self.noise_sigma <= 0:
            return image
        out = image.astype(np.float32)
        if self.blur_sigma > 0:
            out = cv2.GaussianBlur(out, (0, 0), self.blur_sigma)
        if self.noise_sigma > 0:
            out += self._rng.normal(0.0, self.noise_sigma, out.shape).astype(np.float32)
        return np.clip(np.rint(out), 0, 255).astype(np.uint8)
