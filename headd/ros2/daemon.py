"""The daemon's ROS 2 node, from its config: the keys it needs the access control to
let out, and the output (and its images' sink) once its bus and cameras are made."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from headd.config import Ros2Section
from headd.drivers.clock import WALL_CLOCK, Clock
from headd.drivers.interface import StereoCamera
from headd.drivers.kinematics import NOMINAL, CameraMount, Kinematics
from headd.drivers.model import HeadModel
from headd.ros2.graph import ADMIN_SPACE
from headd.ros2.images import Ros2ImageSink
from headd.ros2.output import Ros2Output, Sink


def published_keys(ros2: Ros2Section) -> tuple[str, ...]:
    """What the daemon's session must be let to put and declare tokens on ([ros2] off:
    nothing)."""
    if not ros2.enabled:
        return ()
    return (f"{ros2.domain_id}/**", f"{ADMIN_SPACE}/{ros2.domain_id}/**")


def connect_endpoints(connect: tuple[str, ...], ros2: Ros2Section) -> tuple[str, ...]:
    """Where the daemon's session connects: ``connect`` (zenoh.connect, or headd run
    --connect), and the ROS 2 graph's router if [ros2] names one."""
    if not (ros2.enabled and ros2.router) or ros2.router in connect:
        return connect
    return (*connect, ros2.router)


def frames_kinematics(cameras: StereoCamera | None) -> Kinematics:
    """The kinematics of the frames on /tf: the head calibration's, if the cameras have
    one, less each camera's mounting roll and pitch (the remapped images undo them: each
    image's optical frame is its vergence platform's); else the model's."""
    head: Any = getattr(getattr(cameras, "calibration", None), "kinematics", None)
    if head is None:
        return NOMINAL
    k: Kinematics = head.kinematics

    def level(mount: CameraMount) -> CameraMount:
        return replace(mount, roll_deg=0.0, pitch_deg=0.0)

    return replace(k, left=level(k.left), right=level(k.right))


def open_ros2(ros2: Ros2Section, sink: Sink, model: HeadModel, cameras: StereoCamera | None,
              clock: Clock = WALL_CLOCK) -> tuple[Ros2Output | None, Ros2ImageSink | None]:
    """The node declared on ``sink``, and its images' sink for the cameras' feed (None
    without cameras or an image rate); ([ros2] off) None, None."""
    if not ros2.enabled:
        return None, None
    output = Ros2Output(sink, model, ros2.domain_id, ros2.namespace, frames_kinematics(cameras))
    output.open()
    if cameras is None or ros2.image_rate_hz <= 0:
        return output, None
    return output, Ros2ImageSink(output, model.camera, ros2.image_rate_hz, ros2.jpeg_quality,
                                 clock)
