"""The whole simulated head in one process, on lockstep time: for experiments and tests.

The clock, the head's mechanics, a motion backend and the rendered cameras, all on one
model, and the ground truth the simulation knows. The motion backend is the in-process
``sim`` one, or ``modbus``: the real Modbus driver talking to the simulated drives over
127.0.0.1 TCP, so the closed loop runs unchanged through a wire protocol.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from headd.assembly import Head, assemble
from headd.drivers.interface import MotionController
from headd.drivers.model import KIEL, HeadModel
from headd.sim.backend import SimController, SimStereoCamera
from headd.sim.clock import SimClock
from headd.sim.mechanics import SimHead
from headd.sim.scene import Scene, build_scene

RIG_MOTION = ("sim", "modbus")


@dataclass
class SimRig:
    model: HeadModel
    clock: SimClock
    head: SimHead
    motion: MotionController
    cameras: SimStereoCamera
    scene: Scene
    assembled: Head                  # as headd assembles it: calibrated, aiming in true angles
    server: Any = None               # the protocol server between motion and head, if any

    @classmethod
    def build(cls, scene: str | Scene = "lab", model: HeadModel = KIEL, *, seed: int = 0,
              noise_sigma: float = 0.0, blur_sigma: float = 0.0,
              plane_distance_mm: float = 2000.0, home: bool = True,
              motion: str = "sim", settle_error_counts: float = 0.0,
              colour: bool = False, unit: int = 0, fps: float | None = 25.0,
              textures: str = "procedural", calibration: str | None = None) -> SimRig:
        """A homed head (unless ``home`` is false) looking at ``scene`` (a name of
        :func:`build_scene`, textured by ``seed`` from the set ``textures``, or a scene).
        ``seed`` also draws the cameras' noise and where each move settles within
        ``settle_error_counts`` of its target (the servo holds the encoder, not the
        shaft); ``colour``: BGR frames of a
        coloured scene; ``unit``: which simulated unit (0: the ideal head); ``fps``: the
        cameras' frame rate on the lockstep clock (None: each grab renders the present)."""
        if motion not in RIG_MOTION:
            raise ValueError(f"unknown rig motion backend {motion!r}; allowed: "
                             f"{', '.join(RIG_MOTION)}")
        config = rig_config(model, calibration)      # a wrong file fails before anything runs
        clock = SimClock()
        head = SimHead(model, clock, settle_error_counts=settle_error_counts, seed=seed,
                       unit=unit)
        server = None
        controller: MotionController
        if motion == "modbus":
            from headd.drivers.modbus import ModbusController
            from headd.sim.modbus_server import ModbusServer

            server = ModbusServer(head, rtu=False).start()
            # The drives run on the lockstep clock; the wire's timeouts are real time.
            controller = ModbusController(model, port=server.tcp_address, transport="tcp",
                                          timeout_s=2.0, retries=0, clock=clock)
        else:
            controller = SimController(model, clock=clock, head=head)
        if isinstance(scene, str):
            scene = build_scene(scene, seed=seed, distance_mm=plane_distance_mm,
                                textures=textures)
        cameras = SimStereoCamera(model, head, scene, clock=clock, noise_sigma=noise_sigma,
                                  blur_sigma=blur_sigma, seed=seed, colour=colour, fps=fps)
        assembled = assemble(config, motion=controller, cameras=cameras)
        rig = cls(model, clock, head, controller, cameras, scene, assembled, server)
        try:
            controller.open()
            cameras.open()
            controller.activate()
            if home:
                controller.home()
                controller.wait_homed(timeout_s=60.0)
        except BaseException:
            rig.close()
            raise
        return rig

    def close(self) -> None:
        """Close the motion link and stop the protocol server (safe twice)."""
        self.motion.close()
        self.cameras.close()
        if self.server is not None:
            self.server.stop()
            self.server = None

    def __enter__(self) -> SimRig:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def show(self, scene: Scene) -> None:
        """Change the world in front of the head: the same head, homed where it is, now
        sees ``scene`` (the linear unit carries the next object to the next place)."""
        self.scene = scene
        self.cameras.show(scene)

    def truth(self, joints: dict[str, float]) -> float | None:
        """The true distance of the point a fixation at ``joints`` should measure."""
        return self.cameras.truth(joints)

    def true_joints(self) -> dict[str, float]:
        return self.head.joint_angles_deg()


def rig_config(model: HeadModel, calibration: str | None) -> Any:
    """The simulated head's config: ``model``, with the calibration file ``calibration``
    checked to be of that head, model and image size (a CalibrationError naming the
    difference; None: uncalibrated)."""
    from headd.backends import check_assembly
    from headd.config import default_config, parse_config, with_calibration

    if calibration is None:
        return replace(default_config(), model=model)
    config = parse_config({"head": {"model": model.name}}, source=f"the {model.name} head")
    config = with_calibration(replace(config, model=model), calibration)
    check_assembly(config)
    return config
