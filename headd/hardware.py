"""From a validated config to an (unopened) driver, through the registry by name."""

from __future__ import annotations

from drivers.clock import WALL_CLOCK, Clock
from drivers.interface import MotionController, StereoCamera
from drivers.registry import camera_backend, open_motion
from headd.config import Config


def make_motion(config: Config, clock: Clock = WALL_CLOCK) -> MotionController:
    m = config.motion
    options = {"sim": {},
               "trc": {"port": m.port, "baudrate": m.baudrate, "timeout_s": m.timeout_s,
                       "retries": m.retries},
               "modbus": {"port": m.port, "transport": m.transport, "baudrate": m.baudrate,
                          "parity": m.parity, "timeout_s": m.timeout_s,
                          "retries": m.retries}}[m.backend]
    return open_motion(m.backend, config.model, clock=clock,
                       position_margin_deg=m.position_margin_deg, **options)


def make_cameras(config: Config, motion: MotionController,
                 clock: Clock = WALL_CLOCK) -> StereoCamera | None:
    """The configured stereo camera, or None for ``cameras.backend = "none"``. Simulated
    cameras render from the simulated axes of the ``sim`` motion backend."""
    cams = config.cameras
    if cams.backend == "none":
        return None
    if cams.backend == "v4l2":
        cam = config.model.camera
        return camera_backend("v4l2")(cams.left, cams.right, width=cam.width, height=cam.height,
                                      fourcc=cams.fourcc, fps=cams.fps, clock=clock)
    if cams.backend == "sim":
        from sim.scene import build_scene

        head = getattr(motion, "head", None)
        if head is None:
            raise ValueError("simulated cameras need the sim motion backend")
        return camera_backend("sim")(config.model, head, build_scene(config.cameras.scene),
                                     clock=clock)
    raise ValueError(f"unknown camera backend {config.cameras.backend!r}")
