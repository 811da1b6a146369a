"""The daemon's ROS 2 node, from its config: the keys it needs the access control to
let out (and, for its commands, in), and the output (and its images' sink, and its
commands) once its bus and cameras are made."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import Any

from headd.config import Ros2Section
from headd.drivers.clock import WALL_CLOCK, Clock
from headd.drivers.interface import StereoCamera
from headd.drivers.kinematics import NOMINAL, CameraMount, Kinematics
from headd.drivers.model import HeadModel
from headd.ros2.commands import SERVICES, CommandBus, Ros2Commands, entities
from headd.ros2.graph import ADMIN_SPACE, Node
from headd.ros2.images import Ros2ImageSink
from headd.ros2.output import NODE_NAME, TOPICS, Ros2Output, Sink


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


def command_keys(ros2: Ros2Section) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The keys of the node's services and of its command topics, which only the
    commanders may query and put on ([ros2] off: none)."""
    if not ros2.enabled:
        return (), ()
    keyed = entities(Node(ros2.domain_id, "", 0, ros2.namespace, NODE_NAME), 1)
    return (tuple(e.key() for n, e in keyed.items() if n in SERVICES),
            tuple(e.key() for n, e in keyed.items() if n not in SERVICES))


def ros2_access(ros2: Ros2Section) -> dict[str, tuple[str, ...]]:
    """What the bus's access control lets through for the node (:class:`headd.bus.
    BusSettings`' ``published``, ``services`` and ``inputs``)."""
    services, inputs = command_keys(ros2)
    return {"published": published_keys(ros2), "services": services, "inputs": inputs}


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
              clock: Clock = WALL_CLOCK,
              readings: Callable[[], Mapping[str, float]] | None = None
              ) -> tuple[Ros2Output | None, Ros2ImageSink | None]:
    """The node declared on ``sink``, and its images' sink for the cameras' feed (None
    without cameras or an image rate); ([ros2] off) None, None. With ``readings`` (the
    axes' last encoder readings) and a sink that takes commands (the daemon's bus, serving
    them), the node's services and command topics too."""
    if not ros2.enabled:
        return None, None
    output = Ros2Output(sink, model, ros2.domain_id, ros2.namespace, frames_kinematics(cameras))
    output.open()
    if readings is not None and hasattr(sink, "take"):
        bus: CommandBus = sink       # type: ignore[assignment]
        Ros2Commands(bus, model, output.kinematics, output.prefix, readings).open(
            output.node, len(TOPICS) + 1)
    if cameras is None or ros2.image_rate_hz <= 0:
        return output, None
    return output, Ros2ImageSink(output, model.camera, ros2.image_rate_hz, ros2.jpeg_quality,
                                 clock)
