"""Commands from ROS 2, on rmw_zenoh's conventions (:mod:`headd.ros2.graph`), in the
node's namespace: the services ``home``, ``stop`` and ``explore`` (``std_srvs/srv/Trigger``:
queryables with ``SS`` tokens), and the topics ``look_at`` (``geometry_msgs/msg/
PointStamped``: a fixation on the point) and ``joint_command`` (``sensor_msgs/msg/
JointState``: a move), subscribers with ``MS`` tokens.

Each is turned into the payload of the daemon's own command of that name (``fixate``,
``move``) and taken by the bus as the command queryables' are (:meth:`headd.bus.Bus.take`):
the same handlers, the same queue, a stop ahead of everything. A service's reply says in
its ``message`` what was done or why not; a topic has no reply, so what was refused is
logged, in one line naming what was wrong.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import zenoh

from headd.bus.messages import CommandError, shorten
from headd.bus.replies import summary
from headd.drivers.interface import clamped_to_soft_limits
from headd.drivers.kinematics import Kinematics, camera_poses, direction_angles
from headd.drivers.model import HeadModel
from headd.ros2 import messages as msg
from headd.ros2.frames import TO_ROS, joint_reading, poses_in_base
from headd.ros2.graph import Node, Publication, attachment, read_attachment

log = logging.getLogger(__name__)

SERVICES = ("home", "stop", "explore")        # each the daemon's command of that name
# topic: (type, the daemon's command it becomes)
TOPICS = {"look_at": (msg.POINT_STAMPED, "fixate"), "joint_command": (msg.JOINT_STATE, "move")}
NO_GID = bytes(16)

Respond = Callable[[dict[str, Any] | None, str | None], None]


class CommandBus(Protocol):
    """The daemon's bus (:class:`headd.bus.Bus`): where the commands go."""

    def take(self, name: str, payload: dict[str, Any], respond: Respond, *,
             sender: str = ...) -> None: ...
    def refuse(self, respond: Respond, error: str) -> None: ...
    def declare_queryable(self, key: str, callback: Callable[[zenoh.Query], None]) -> None: ...
    def declare_subscriber(self, key: str, callback: Callable[[zenoh.Sample], None]
                           ) -> None: ...
    def declare_token(self, key: str) -> None: ...


def entities(node: Node, first_id: int) -> dict[str, Publication]:
    """The services' and subscriptions' entities of ``node``, their ids from ``first_id``."""
    trigger = msg.type_hash(msg.TRIGGER)
    out = {name: node.service(first_id + i, name, msg.TRIGGER, trigger)
           for i, name in enumerate(SERVICES)}
    for i, (name, (ros_type, _)) in enumerate(TOPICS.items(), first_id + len(SERVICES)):
        out[name] = node.subscription(i, name, ros_type, msg.type_hash(ros_type))
    return out


@dataclass
class Ros2Commands:
    """``readings``: the axes' last encoder readings [deg], for the frames of a
    ``look_at``; ``kinematics`` and ``prefix`` those of the frames on /tf."""

    bus: CommandBus
    model: HeadModel
    kinematics: Kinematics
    prefix: str
    readings: Callable[[], Mapping[str, float]]

    def open(self, node: Node, first_id: int) -> None:
        """Each service's queryable and each topic's subscriber, and their tokens."""
        converters = {"look_at": self.look_at_payload, "joint_command": self.joint_payload}
        for name, entity in entities(node, first_id).items():
            if name in SERVICES:
                self.bus.declare_queryable(entity.key(), self._server(name, entity.key()))
            else:
                self.bus.declare_subscriber(entity.key(),
                                            self._subscriber(name, converters[name]))
            self.bus.declare_token(entity.token())

    def _server(self, command: str, key: str) -> Callable[[zenoh.Query], None]:
        """A service's queryable: a Trigger request taken as ``command``, answered with a
        Trigger response and the request's sequence number and client GID."""
        def answer(query: zenoh.Query) -> None:
            sequence, gid = 0, NO_GID
            try:
                if query.attachment is not None:
                    sequence, _, gid = read_attachment(query.attachment.to_bytes())
            except ValueError:
                pass                      # answered below: no rmw_zenoh request

            def respond(body: dict[str, Any] | None, error: str | None) -> None:
                text = error if error is not None else summary(command, body or {})
                try:
                    query.reply(key, msg.trigger_response(error is None, text),
                                attachment=attachment(sequence, time.time_ns(), gid))
                except zenoh.ZError as err:         # the client went away
                    log.info("could not reply to ROS 2 %s: %s", command, err)
                finally:
                    query.drop()         # now: as the command queryables do (headd.bus)
                if error is not None:
                    log.info("ROS 2 service %s refused: %s", command, error)

            if command == "stop":
                # A stop is taken however it is asked for (a wildcard, no attachment):
                # it only halts the head, and must never be held up.
                self.bus.take(command, {}, respond, sender=f"ROS 2 service {key}")
            elif str(query.key_expr) != key:
                self.bus.refuse(respond, f"{command}: the query is for "
                                f"{shorten(str(query.key_expr))!r}; a service runs only on "
                                f"its exact key ({key}, no wildcards)")
            elif gid == NO_GID:
                self.bus.refuse(respond, f"{command}: the request has no rmw_zenoh "
                                "attachment (sequence number, timestamp, client GID)")
            else:
                self.bus.take(command, {}, respond, sender=f"ROS 2 service {key}")
        return answer

    def _subscriber(self, topic: str, convert: Callable[[bytes], dict[str, Any]]
                    ) -> Callable[[zenoh.Sample], None]:
        """A topic's subscriber: each message taken as its command; the outcome logged."""
        command = TOPICS[topic][1]

        def respond(body: dict[str, Any] | None, error: str | None) -> None:
            if error is not None:
                log.warning("ROS 2 %s refused: %s", topic, error)
            else:
                log.debug("ROS 2 %s: %s done", topic, command)   # the bus logs it

        def take(sample: zenoh.Sample) -> None:
            try:
                payload = convert(sample.payload.to_bytes())
            except CommandError as err:
                self.bus.refuse(respond, str(err))
                return
            except Exception as err:       # on Zenoh's thread: refused, never raised there
                log.exception("ROS 2 %s: internal error", topic)
                self.bus.refuse(respond, f"{topic}: internal error: {shorten(str(err))}")
                return
            # A topic may stream (a teleop's joint_command at 50 Hz): its commands are
            # journalled with -v; a refusal always (respond).
            self.bus.take(command, payload, respond, sender=f"ROS 2 topic {topic}",
                          level=logging.DEBUG)
        return take

    def look_at_payload(self, data: bytes) -> dict[str, Any]:
        """A ``PointStamped`` in any frame on /tf as a fixation's direction in headd's
        world frame (azimuth, elevation [deg] from the cyclopean point)."""
        point = decoded(data, msg.POINT_STAMPED, "look_at")
        p = np.array([point.point.x, point.point.y, point.point.z], float)
        if not np.all(np.isfinite(p)):
            raise CommandError(f"look_at: the point ({p[0]:g}, {p[1]:g}, {p[2]:g}) m is not "
                               "finite")
        frame = point.header.frame_id
        readings = self.readings()
        if not set(self.model.axes) <= set(readings):
            raise CommandError("look_at: where the head is is not known yet (no state read "
                               "since the daemon started); try again")
        poses = poses_in_base(self.model, readings, self.kinematics, self.prefix)
        if frame not in poses:
            raise CommandError(f"look_at: frame {shorten(repr(frame))} is not one headd "
                               f"publishes on /tf; its frames: {', '.join(poses)}")
        rotation, translation = poses[frame]
        world_mm = TO_ROS.T @ (rotation @ p + translation) * 1000.0
        if float(np.linalg.norm(world_mm)) < 1.0:
            raise CommandError("look_at: the point is within 1 mm of the head's cyclopean "
                               "point (the origin of base): it has no direction")
        azimuth, elevation = direction_angles(self.from_right_camera(world_mm))
        return {"azimuth_deg": azimuth, "elevation_deg": elevation}

    def from_right_camera(self, point_mm: np.ndarray) -> np.ndarray:
        """The direction a fixation on a world point takes: a fixation aims the right
        camera along its direction from where the right camera is once the head has
        turned to the view (pan at the direction's azimuth), not from the cyclopean
        point; from there, its optical axis passes through the point (from the
        cyclopean point it would miss it by up to half the baseline)."""
        joints = dict(self.readings())
        direction = point_mm / np.linalg.norm(point_mm)
        pan = self.model.axes.get("pan")
        for _ in range(3):          # the camera's centre moves with pan: a few rounds
            if pan is not None:
                joints["pan"] = clamped_to_soft_limits(pan, direction_angles(direction)[0])
            _, right = camera_poses(self.model, joints)
            offset = point_mm - right.centre
            if float(np.linalg.norm(offset)) < 1.0:
                raise CommandError("look_at: the point is within 1 mm of the right "
                                   "camera's centre: it has no direction")
            direction = offset / np.linalg.norm(offset)
        return direction

    def joint_payload(self, data: bytes) -> dict[str, Any]:
        """A ``JointState`` as a move: its positions the targets, its velocities (if any)
        the speeds (headd's move takes one fraction of the configured speeds for all the
        axes it sends: the smallest the velocities ask for)."""
        state = decoded(data, msg.JOINT_STATE, "joint_command")
        names, positions = list(state.name), [float(v) for v in state.position]
        velocities = [float(v) for v in state.velocity]
        if not names or len(positions) != len(names) or (velocities
                                                         and len(velocities) != len(names)):
            raise CommandError(f"joint_command: {len(names)} names, {len(positions)} "
                               f"positions and {len(velocities)} velocities: give a position "
                               "for each name (and a velocity for each, or none)")
        if len(set(names)) != len(names):
            raise CommandError(f"joint_command: a joint named twice in {shorten(str(names))}")
        payload: dict[str, Any] = {"axes": {n: joint_reading(v)
                                            for n, v in zip(names, positions, strict=True)},
                                   "wait": False}
        if velocities:
            payload["speed"] = min(self._fraction(n, v)
                                   for n, v in zip(names, velocities, strict=True))
        return payload

    def _fraction(self, name: str, velocity: float) -> float:
        """A joint's velocity [rad/s] as the fraction of its axis's configured speed."""
        axis = self.model.axes.get(name)
        if axis is None:
            return 1.0                  # the move refuses the name, with the head's axes
        speed = abs(joint_reading(velocity))
        if not math.isfinite(speed) or speed == 0.0 or speed > axis.speed_deg_s * (1 + 1e-9):
            raise CommandError(
                f"joint_command: velocity of {name} {velocity:g} rad/s: give a speed in (0, "
                f"{math.radians(axis.speed_deg_s):.6g}] rad/s (its configured "
                f"{axis.speed_deg_s:g} deg/s), or no velocities for the configured speeds")
        return min(1.0, speed / axis.speed_deg_s)


def decoded(data: bytes, ros_type: str, topic: str) -> Any:
    """A message's CDR decoded, or a :class:`CommandError` naming the topic."""
    try:
        return msg.decode(data, ros_type)
    except Exception as err:       # rosbags raises several kinds on bytes it cannot read
        raise CommandError(f"{topic}: not a {ros_type} in CDR ({shorten(str(err))})") from None
