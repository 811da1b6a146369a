"""The in-process ``sim`` backends: the driver interface directly on :class:`SimHead`,
and cameras that render a scene from its true joint angles.

No wire in between, so it runs on lockstep simulated time for experiments and
tests; the protocol servers drive the very same model for the real drivers.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

from headd.drivers.clock import WALL_CLOCK, Clock
from headd.drivers.dialect import builtin_dialect
from headd.drivers.errors import (
    HeadError,
    HeadTimeoutError,
    NotAvailableError,
    NotConfiguredError,
)
from headd.drivers.interface import (
    AxisState,
    ControllerInfo,
    MotionController,
    StereoCamera,
    StereoFrame,
    fault_reason,
)
from headd.drivers.model import DEFAULT_POSITION_MARGIN_DEG, SIDES, AxisSpec, HeadModel
from headd.sim.fault_socket import FaultSocket
from headd.sim.faults import IN_PROCESS_COMMANDS, FaultCommand, axes_report, refuse_unsimulated
from headd.sim.mechanics import SimAxis, SimCommandError, SimHead
from headd.sim.optics import UnitOptics
from headd.sim.scene import Scene


class SimController(MotionController):
    backend_name = "sim"

    def __init__(self, model: HeadModel, *, clock: Clock = WALL_CLOCK,
                 head: SimHead | None = None, unit: int = 0, faults: str = "",
                 position_margin_deg: float = DEFAULT_POSITION_MARGIN_DEG,
                 **_ignored: object) -> None:
        """``unit``: which simulated unit (:mod:`headd.sim.unit`), when ``head`` is not
        given. ``faults``: the path of a Unix socket that takes the fault commands while
        the controller is open (``[sim] faults``; "": none)."""
        super().__init__(model, clock=clock, position_margin_deg=position_margin_deg)
        self.head = head if head is not None else SimHead(model, clock, unit=unit)
        self._fault_socket = FaultSocket(faults, self) if faults else None
        self.resets_injected = 0
        # ``disconnect SECONDS``: until then (on the head's clock, whose waits a fast
        # clock leaps over as it does the recovery's backoff) the controller answers
        # nothing, opening included.
        self._unplugged_until = 0.0

    def _open_device(self) -> ControllerInfo:
        if self._fault_socket is not None and not self._fault_socket.serving:
            self._fault_socket.start()
        self._require_cable()
        return ControllerInfo(backend="sim", model="simulated head", version="1",
                              extra={"head_model": self.model.name})

    def _close_device(self) -> None:
        pass

    def close(self) -> None:
        """Close, and the fault socket goes; a reconnect (which closes the device and
        opens it again) keeps it, as a cable pulled leaves ``headd sim``'s stdin."""
        try:
            super().close()
        finally:
            if self._fault_socket is not None:
                self._fault_socket.stop()

    def apply_fault(self, command: FaultCommand) -> dict[str, Any]:
        """Act on one command of :mod:`headd.sim.faults` that the in-process simulator
        simulates (IN_PROCESS_COMMANDS: it has no line to garble, only a cable to pull
        and a controller to reset); what is in force afterwards."""
        refuse_unsimulated(command, IN_PROCESS_COMMANDS, "the in-process simulator",
                           "it has no line to fault", 'with motion.backend = "sim"')
        with self._lock:             # between two of the driver's calls, never inside one
            if command.name == "reset":
                self.resets_injected += 1
                self.head.reset()
            elif command.name == "disconnect":
                self._unplugged_until = self.clock.monotonic() + float(command.value or 0.0)
            elif command.name == "none":
                self._unplugged_until = 0.0
            unplugged = self.clock.monotonic() < self._unplugged_until
        report: dict[str, Any] = {"active": ["disconnect"] if unplugged else [],
                                  "resets": self.resets_injected}
        if command.name == "status":
            report["axes"] = axes_report(self.head)
        return report

    def _require_cable(self) -> None:
        if self.clock.monotonic() < self._unplugged_until:
            raise NotAvailableError("the simulated controller does not answer: its cable is "
                                    "out (fault command disconnect)")

    def _command(self, spec: AxisSpec, action: Callable[[SimAxis], None]) -> None:
        self._require_cable()
        with self.head.lock:
            self.head.update()
            try:
                action(self.head.axis(spec.motor))
            except SimCommandError as err:
                # No line in-process: the error as the built-in dialect codes it.
                dialect = builtin_dialect()
                code = dialect.code(err.error)
                cls: type[HeadError] = dialect.error_class(code)
                raise cls(f"{spec.name}: {dialect.error_text(code)}", axis=spec.name,
                          code=code) from err

    def _read_states(self) -> dict[str, AxisState]:
        return self._read_axis_states(list(self.model.axes.values()))

    def _read_axis_states(self, axes: list[AxisSpec]) -> dict[str, AxisState]:
        self._require_cable()
        with self.head.lock:
            self.head.update()
            states = {}
            for spec in axes:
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


class FrameTiming:
    """When a free-running camera at ``fps`` exposes and delivers its frames, on the
    simulator's clock: frame k is exposed (the middle of its exposure) at
    ``start + k / fps`` and delivered ``latency_frames`` periods later. A grab waits for
    the next frame to be delivered (one delivered at this very instant is taken at
    once); a loop that falls behind skips the frames delivered meanwhile, counted in
    ``skipped``."""

    def __init__(self, clock: Clock, fps: float, latency_frames: float) -> None:
        if not (fps > 0 and np.isfinite(fps)):
            raise ValueError(f"fps {fps!r}: allowed is a positive number")
        self.clock = clock
        self.period_s = 1.0 / fps
        self.latency_s = latency_frames * self.period_s
        self.start = clock.monotonic()
        self.last: int = -1
        self.skipped = 0

    def restart(self) -> None:
        self.start = self.clock.monotonic()
        self.last = -1

    def delivery(self, k: int) -> float:
        return self.start + k * self.period_s + self.latency_s

    def next_frame(self) -> tuple[int, float]:
        """Wait for the next frame; its number and its exposure time."""
        now = self.clock.monotonic()
        k = max(self.last + 1,
                int(np.ceil((now - self.start - self.latency_s) / self.period_s - 1e-9)))
        if self.last >= 0:
            self.skipped += k - self.last - 1
        self.clock.sleep(self.delivery(k) - now)
        self.last = k
        return k, self.start + k * self.period_s


class SimStereoCamera(StereoCamera):
    """Two cameras rendered from the simulated head's true joint angles (the axes'
    actual positions, not the commanded ones), through the head's unit
    (:mod:`headd.sim.unit`): each camera's intrinsics, lens distortion, mounting,
    photometry and noise, and motion blur over its exposure while the axes move.

    With ``fps``, the cameras run free at that rate on the simulator's clock
    (:class:`FrameTiming`): a grab waits for the next frame, shows the head where it was
    at that frame's exposure, and is stamped with the exposure time (its middle), not
    with the later delivery. Without, a grab renders the present at once (off line).
    ``threaded`` (on the wall clock only): a thread renders each frame as it is
    delivered, as a camera forms its images whether or not they are grabbed, so the
    grabbing loop does not pay for the rendering."""

    backend_name = "sim"

    def __init__(self, model: HeadModel, head: SimHead, scene: Scene, *,
                 clock: Clock = WALL_CLOCK, noise_sigma: float = 0.0, blur_sigma: float = 0.0,
                 seed: int = 0, colour: bool = False, fps: float | None = None,
                 threaded: bool = False, sides: tuple[str, ...] = SIDES) -> None:
        if model.camera.width < 16 or model.camera.height < 15:
            raise ValueError("camera too small to render")
        if not sides or any(side not in SIDES for side in sides):
            raise ValueError(f"sides {sides!r}: the sim's cameras are {SIDES}")
        self.sides = tuple(sides)
        self.model = model
        self.head = head
        self.clock = clock
        self.noise_sigma = noise_sigma
        self.blur_sigma = blur_sigma
        self._colour = colour
        self._seed = seed
        self._optics = UnitOptics(model, head.unit, seed)
        self.timing = None if fps is None else FrameTiming(clock, fps,
                                                            head.unit.latency_frames)
        self.paced = self.timing is not None
        if threaded and self.timing is None:
            raise ValueError("a threaded sim camera needs an fps to run at")
        self.threaded = threaded
        self.show(scene)
        self._rng = np.random.default_rng(seed)
        self._sequence = 0
        self._open = False
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._ready = threading.Condition()
        # The newest frame rendered: its number, the pair, its exposure, when it was ready.
        self._latest: tuple[int, np.ndarray, np.ndarray, float, float] | None = None
        self._taken = -1
        self.rendered = 0                       # frames the thread rendered

    def bump(self, side: str, yaw_deg: float) -> None:
        """Knock the ``side`` camera round on its mounting by ``yaw_deg`` (a camera moved
        after calibration: what ``headd calibrate check`` is to find)."""
        from dataclasses import replace

        unit = self._optics.unit
        cam = unit.camera(side)
        roll, pitch, yaw = cam.mount_deg
        cam = replace(cam, mount_deg=(roll, pitch, yaw + yaw_deg))
        if unit.ideal:
            raise ValueError("unit 0 is the head model itself: bump a unit N >= 1")
        self._optics.unit = replace(unit, **{side: cam})

    def show(self, scene: Scene) -> None:
        """Look at ``scene`` from now on (the world changed in front of the head)."""
        self.scene = scene
        self.renderers = self._optics.renderers(scene)
        self.colour = self._colour and scene.colour     # BGR frames; grey otherwise

    def open(self) -> None:
        if not self._open and self.timing is not None:
            self.timing.restart()
        self._open = True
        if self.threaded and self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="sim-cameras", daemon=True)
            self._thread.start()

    def close(self) -> None:
        self._open = False
        thread, self._thread = self._thread, None
        if thread is not None:
            self._stop.set()
            with self._ready:
                self._ready.notify_all()
            thread.join(timeout=5.0)

    def _run(self) -> None:
        """Each frame rendered as it is delivered (a slow render skips frames)."""
        timing = self.timing
        assert timing is not None
        k = 0
        while not self._stop.is_set():
            wait = timing.delivery(k) - self.clock.monotonic()
            if wait > 0 and self._stop.wait(wait):
                break
            t = timing.start + k * timing.period_s
            left, right = self._expose(t)
            with self._ready:
                self._latest = (k, left, right, t, self.clock.monotonic())
                self.rendered += 1
                self._ready.notify_all()
            now = self.clock.monotonic()
            k = max(k + 1, int(np.ceil((now - timing.start - timing.latency_s)
                                       / timing.period_s - 1e-9)))

    def render(self, joints: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
        """The pair seen at the true ``joints`` (no sensor noise, no motion blur): for
        experiments and ground truth."""
        return self._optics.draw(self.renderers, joints, noise=False, grey=self._grey)

    @property
    def _grey(self) -> bool:
        return self.scene.colour and not self.colour

    def truth(self, joints: dict[str, float],
              pixel: tuple[float, float] | None = None) -> float | None:
        """The true distance from the cyclopean point of the scene point the right camera
        sees at its raw ``pixel`` (by default the image centre) when the encoders read
        ``joints``: what a fixation that centres that pixel should measure."""
        true = self.head.true_angles(joints)
        found = self._optics.centre_ray(true, pixel)
        hit = self.scene.ray_distance(*found)
        if hit is None:
            return None
        return float(np.linalg.norm(found[0] + hit[0] * found[1]))

    def true_centre_disparity(self, joints: dict[str, float]) -> float:
        """The true disparity at the image centre at the true ``joints`` (px; NaN: nothing
        there): for scoring an experiment, from the simulation's truth."""
        return self._optics.centre_disparity(self.scene, joints)

    def grab(self) -> StereoFrame:
        if not self._open:
            raise NotConfiguredError("sim camera is not open")
        if self.threaded:
            return self._grab_rendered()
        if self.timing is None:
            t = self.clock.monotonic()
        else:
            _, t = self.timing.next_frame()
        self._sequence += 1                     # grabs, as V4L2's driver counts them
        left, right = self._expose(t)
        return StereoFrame(left, right, t, t, self._sequence)

    def _grab_rendered(self) -> StereoFrame:
        timing = self.timing
        assert timing is not None
        asked = self.clock.monotonic()

        def arrived() -> bool:
            # The next frame ready from now on, as the lockstep grab waits for the next
            # delivery (here a frame is ready once rendered, a little after its delivery).
            return not self._open or (self._latest is not None and self._latest[0] > self._taken
                                      and self._latest[4] >= asked)

        with self._ready:
            if not self._ready.wait_for(arrived, timeout=5.0):
                raise HeadTimeoutError("the sim cameras delivered no frame within 5 s")
            if not self._open or self._latest is None:
                raise NotConfiguredError("sim camera is not open")
            k, left, right, t, _ = self._latest
        if self._taken >= 0:
            timing.skipped += k - self._taken - 1
        self._taken = k
        self._sequence += 1
        return StereoFrame(left, right, t, t, self._sequence)

    def _expose(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The pair exposed at ``t`` (its middle), as delivered."""
        # What the sensor integrated: the head at the exposure's middle, blurred along
        # its motion from the exposure's start to its end.
        half = self.head.unit.exposure_s / 2.0
        joints = self.head.joint_angles_at(t)
        motion = None
        if half > 0:
            start, end = self.head.joint_angles_at(t - half), self.head.joint_angles_at(t + half)
            motion = None if start == end else (start, end)
        left, right = self._optics.draw(self.renderers, joints, motion, noise=True,
                                        grey=self._grey, sides=self.sides)
        return self._degrade(left), self._degrade(right)

    def _degrade(self, image: np.ndarray | None) -> np.ndarray | None:
        if image is None or (self.blur_sigma <= 0 and self.noise_sigma <= 0):
            return image
        out = image.astype(np.float32)
        if self.blur_sigma > 0:
            out = cv2.GaussianBlur(out, (0, 0), self.blur_sigma)
        if self.noise_sigma > 0:
            out += self._rng.normal(0.0, self.noise_sigma, out.shape).astype(np.float32)
        return np.clip(np.rint(out), 0, 255).astype(np.uint8)
