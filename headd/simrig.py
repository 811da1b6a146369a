"""The whole simulated head in one process, on lockstep time: for experiments and tests.

The clock, the head's mechanics, the ``sim`` motion backend and the rendered cameras,
all on one model, and the ground truth the simulation knows.
"""

from __future__ import annotations

from dataclasses import dataclass

from drivers.model import KIEL, HeadModel
from sim.backend import SimController, SimStereoCamera
from sim.clock import SimClock
from sim.mechanics import SimHead
from sim.scene import Scene, build_scene


@dataclass
class SimRig:
    model: HeadModel
    clock: SimClock
    head: SimHead
    motion: SimController
    cameras: SimStereoCamera
    scene: Scene

    @classmethod
    def build(cls, scene: str | Scene = "lab", model: HeadModel = KIEL, *, seed: int = 0,
              noise_sigma: float = 0.0, blur_sigma: float = 0.0,
              plane_distance_mm: float = 2000.0, home: bool = True) -> "SimRig":
        clock = SimClock()
        head = SimHead(model, clock)
        motion = SimController(model, clock=clock, head=head)
        if isinstance(scene, str):
            scene = build_scene(scene, seed=seed, distance_mm=plane_distance_mm)
        cameras = SimStereoCamera(model, head, scene, clock=clock, noise_sigma=noise_sigma,
                                  blur_sigma=blur_sigma, seed=seed)
        motion.open()
        cameras.open()
        motion.activate()
        if home:
            motion.home()
            motion.wait_homed(timeout_s=60.0)
        return cls(model, clock, head, motion, cameras, scene)

    def truth(self, joints: dict[str, float]) -> float | None:
        """The true distance of the point a fixation at ``joints`` should measure."""
        return self.cameras.truth(joints)

    def true_joints(self) -> dict[str, float]:
        return self.head.joint_angles_deg()
