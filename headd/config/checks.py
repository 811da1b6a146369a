"""The rules between keys, beyond each key's own: what a backend needs, keys that go
together, and the files the access control names. Each raises a ConfigError naming the
key at fault."""

from __future__ import annotations

import re
from dataclasses import replace

from headd.config.errors import ConfigError, show
from headd.config.files import read_dialect, read_text_file, read_users
from headd.config.rosnames import name_problem
from headd.config.sections import (
    CalibrationSection,
    CamerasSection,
    DaemonSection,
    HeadSection,
    MotionSection,
    ReplaySection,
    Ros2Section,
    SimSection,
    ZenohSection,
)
from headd.drivers.model import SIDES, AxisSpec, HeadModel


def check_axis_limits(name: str, spec: AxisSpec, source: str) -> None:
    """An axis's soft limits are in order."""
    key = f"axes.{name}"
    if not spec.min_deg < spec.max_deg:
        raise ConfigError(f"{key}.min_deg = {spec.min_deg:g} is not below "
                          f"{key}.max_deg = {spec.max_deg:g}", key=f"{key}.min_deg",
                          source=source)


def check_motors(axes: dict[str, AxisSpec], source: str) -> None:
    """Each axis has its own motor."""
    motors = [a.motor for a in axes.values()]
    for name, spec in axes.items():
        if motors.count(spec.motor) > 1:
            others = [n for n, a in axes.items() if a.motor == spec.motor and n != name]
            raise ConfigError(f"axes.{name}.motor = {spec.motor} is also the motor of "
                              f"{', '.join(others)}: each axis needs its own motor",
                              key=f"axes.{name}.motor", source=source)


def check_motion(motion: MotionSection, model: HeadModel, source: str) -> None:
    """What the chosen motion backend needs beyond each key's own range."""
    if motion.backend in ("trc", "modbus") and not motion.port:
        if motion.backend == "modbus" and motion.transport == "tcp":
            needs = 'host:port, e.g. "127.0.0.1:502"'
        else:
            needs = 'a serial device path or URL, e.g. "/dev/ttyUSB0"'
        raise ConfigError(f'motion.port = "": the {motion.backend} backend needs {needs}',
                          key="motion.port", source=source)
    if motion.backend == "modbus" and motion.transport == "tcp":
        host, sep, port = motion.port.rpartition(":")
        if not (host and sep and port.isdigit() and 0 < int(port) < 65536):
            raise ConfigError(f"motion.port = {show(motion.port)}: with motion.transport = "
                              "\"tcp\" allowed is host:port, e.g. \"127.0.0.1:502\"",
                              key="motion.port", source=source)
    if motion.dialect:
        read_dialect(motion.dialect, "motion.dialect", source)
    if motion.backend == "trc":
        for name, spec in model.axes.items():
            if spec.motor > 32:
                raise ConfigError(f"axes.{name}.motor = {spec.motor}: the trc controller's "
                                  "motors are 1-32", key=f"axes.{name}.motor", source=source)


def check_region(daemon: DaemonSection, source: str) -> None:
    """The region to explore is (low, high) in azimuth and elevation."""
    for key in ("azimuth", "elevation"):
        lo, hi = getattr(daemon, key)
        if lo > hi:
            raise ConfigError(f"daemon.{key} = [{lo:g}, {hi:g}] is not in order (low, high)",
                              key=f"daemon.{key}", source=source)


def resolve_cameras(cameras: CamerasSection, motion: MotionSection, model: HeadModel,
                    source: str) -> CamerasSection:
    """The cameras with their backend decided (sim with the sim motion backend, replay
    with the replay one, else none), what that backend needs, and their image rate within
    the frame rate. A head without vergence (a UniSight) carries one camera, the right."""
    sides = model.camera_sides
    if cameras.backend is None:
        cameras = replace(cameras, backend=motion.backend if motion.backend in ("sim", "replay")
                          else "none")
    if cameras.backend == "replay" and sides != SIDES:
        raise ConfigError(f"cameras.backend = \"replay\" plays a recorded pair; a "
                          f"{model.shape} head has one camera", key="cameras.backend",
                          source=source)
    if cameras.backend == "v4l2":
        _check_v4l2_devices(cameras, sides, model, source)
    if cameras.backend != "none" and sides != SIDES and cameras.left:
        raise ConfigError(f"cameras.left = {show(cameras.left)}: a {model.shape} head carries "
                          "one camera, cameras.right; leave cameras.left out",
                          key="cameras.left", source=source)
    if cameras.backend == "replay" and motion.backend != "replay":
        raise ConfigError(f"cameras.backend = \"replay\" plays a recording with its joint "
                          f"angles and needs motion.backend = \"replay\", not "
                          f"{motion.backend!r}", key="cameras.backend", source=source)
    if cameras.backend == "sim" and motion.backend != "sim":
        raise ConfigError(f"cameras.backend = \"sim\" renders from the simulated axes and "
                          f"needs motion.backend = \"sim\", not {motion.backend!r}",
                          key="cameras.backend", source=source)
    check_camera_controls(cameras, source)
    if cameras.max_skew_s is None:
        cameras = replace(cameras, max_skew_s=1.0 / cameras.fps)
    if cameras.backend != "none" and cameras.publish_hz > cameras.fps:
        raise ConfigError(f"cameras.publish_hz = {cameras.publish_hz:g} is above the frame "
                          f"rate (cameras.fps = {cameras.fps:g}): at most that",
                          key="cameras.publish_hz", source=source)
    return cameras


def _check_v4l2_devices(cameras: CamerasSection, sides: tuple[str, ...], model: HeadModel,
                        source: str) -> None:
    """Each of the head's cameras has a device, its own."""
    for side in sides:
        if not getattr(cameras, side):
            needs = "both cameras" if sides == SIDES else f"its one camera (a {model.shape} head)"
            raise ConfigError(f"cameras.{side} = \"\": the v4l2 backend needs {needs}, e.g. "
                              "\"/dev/v4l/by-id/usb-...-video-index0\"",
                              key=f"cameras.{side}", source=source)
    if cameras.left and cameras.left == cameras.right:
        raise ConfigError(f"cameras.right = {show(cameras.right)} is also cameras.left: "
                          "each side needs its own device", key="cameras.right",
                          source=source)


def check_camera_controls(cameras: CamerasSection, source: str) -> None:
    """A value under an automatic mode needs that mode off; an exposure fits in a frame."""
    for value, mode, what in (("exposure", "auto_exposure", "exposure time"),
                              ("white_balance", "auto_white_balance", "white balance")):
        given = getattr(cameras, value)
        if given is not None and getattr(cameras, mode) is not False:
            now = "left out" if getattr(cameras, mode) is None else "true"
            raise ConfigError(f"cameras.{value} = {given} needs cameras.{mode} = false (it is "
                              f"{now}): a camera in automatic mode keeps its own {what}",
                              key=f"cameras.{value}", source=source)
    if cameras.exposure is not None:
        frame = round(1e4 / cameras.fps)         # a frame period in 100 us units
        if cameras.exposure > frame:
            raise ConfigError(f"cameras.exposure = {cameras.exposure} ({cameras.exposure / 10:g} "
                              f"ms) is longer than a frame at cameras.fps = {cameras.fps:g} "
                              f"({1e3 / cameras.fps:g} ms): the camera would lower its frame "
                              f"rate; allowed is at most {frame}", key="cameras.exposure",
                              source=source)


def check_zenoh_access(z: ZenohSection, source: str) -> None:
    """The access-control keys agree with each other and with the users file."""
    for key in ("operators", "routers"):
        if getattr(z, key) and not z.users_file:
            raise ConfigError(f"zenoh.{key} needs zenoh.users_file: without logins Zenoh "
                              "cannot tell one session from another", key=f"zenoh.{key}",
                              source=source)
    if z.users_file and z.connect:
        # A session the daemon opens is not logged in on the daemon's side: its access
        # control could not tell the router from anyone, and would refuse it everything.
        raise ConfigError("zenoh.connect with zenoh.users_file: the daemon's access control "
                          "cannot name a router it connects to; let the router connect to "
                          "the daemon, logging in as a user named in zenoh.routers",
                          key="zenoh.connect", source=source)
    if z.users_file:
        _check_users(z, source)
    if bool(z.user) != bool(z.password_file):
        raise ConfigError("zenoh.user and zenoh.password_file go together: give both or "
                          "neither", key="zenoh.user" if not z.user else
                          "zenoh.password_file", source=source)
    if z.password_file:
        try:
            read_text_file(z.password_file)
        except (OSError, UnicodeDecodeError) as err:
            raise ConfigError(f"zenoh.password_file = {show(z.password_file)}: cannot read "
                              f"it ({getattr(err, 'strerror', None) or err})",
                              key="zenoh.password_file", source=source) from err


def _check_users(z: ZenohSection, source: str) -> None:
    """The users file can be read, holds users, and holds the operators and routers."""
    try:
        users = read_users(z.users_file)
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"zenoh.users_file = {show(z.users_file)}: cannot read it "
                          f"({getattr(err, 'strerror', None) or err})",
                          key="zenoh.users_file", source=source) from err
    if not users:
        raise ConfigError(f"zenoh.users_file = {show(z.users_file)} holds no "
                          "user:password line", key="zenoh.users_file", source=source)
    for key in ("operators", "routers"):
        for name in getattr(z, key):
            if name not in users:
                raise ConfigError(f"zenoh.{key}: {show(name)} is not a user of "
                                  f"{z.users_file}; its users are {', '.join(users)}",
                                  key=f"zenoh.{key}", source=source)


def check_daemon_timing(daemon: DaemonSection, motion: MotionSection, source: str) -> None:
    """A slow reply is not a stall, and the reconnection backoff is in order."""
    # One exchange may take its timeout for each try, and the resync after a bad one as
    # long again: a loop waiting on it is slow, not stalled.
    slowest_s = 2 * motion.timeout_s * (1 + motion.retries)
    if motion.backend != "sim" and daemon.stall_limit_s < slowest_s:
        raise ConfigError(f"daemon.stall_limit_s = {daemon.stall_limit_s:g} is below "
                          f"{slowest_s:g} s, what one exchange with the controller may take "
                          f"(2 x motion.timeout_s x (1 + motion.retries)): a slow reply "
                          "would count as a stalled loop", key="daemon.stall_limit_s",
                          source=source)
    if daemon.reconnect_initial_s > daemon.reconnect_max_s:
        raise ConfigError(f"daemon.reconnect_initial_s = {daemon.reconnect_initial_s:g} is "
                          f"above daemon.reconnect_max_s = {daemon.reconnect_max_s:g}",
                          key="daemon.reconnect_initial_s", source=source)


def check_calibration(calibration: CalibrationSection, model: HeadModel, source: str) -> None:
    """A head of one camera has no calibration file (the calibration is of a pair). The
    file itself (that it reads, and is of this head, head model and image size) is checked
    by the assembly, :func:`headd.backends.check_assembly`."""
    if calibration.file and model.camera_sides != SIDES:
        raise ConfigError(f"calibration.file = {show(calibration.file)}: a {model.shape} head "
                          "has one camera, and headd's camera calibration is of a pair; leave "
                          "it out", key="calibration.file", source=source)


def resolve_ros2(ros2: Ros2Section, head: HeadSection, cameras: CamerasSection,
                 source: str) -> Ros2Section:
    """[ros2] with its namespace decided (/headd/<head.name> if empty) and its image rate
    within the frame rate."""
    if not ros2.enabled:
        return ros2
    if not ros2.namespace:
        namespace = f"/headd/{head.name}"
        if name_problem(namespace) is not None:
            raise ConfigError(f"ros2.namespace is empty and head.name = {show(head.name)} "
                              f"makes no ROS namespace ({namespace}: a ROS name has only "
                              "letters, digits and _, no token starting with a digit); give "
                              "ros2.namespace, e.g. \"/headd/kiel\"", key="ros2.namespace",
                              source=source)
        ros2 = replace(ros2, namespace=namespace)
    if cameras.backend != "none" and ros2.image_rate_hz > cameras.fps:
        raise ConfigError(f"ros2.image_rate_hz = {ros2.image_rate_hz:g} is above the frame "
                          f"rate (cameras.fps = {cameras.fps:g}): at most that",
                          key="ros2.image_rate_hz", source=source)
    return ros2


def _same_place(a: str, b: str) -> bool:
    """Whether two endpoints name one socket of this machine (a loopback or wildcard
    host is this machine's)."""
    local = ("localhost", "127.0.0.1", "0.0.0.0", "[::1]", "[::]")
    (pa, _, ha), (pb, _, hb) = (re.split(r"[?#]", e, maxsplit=1)[0].partition("/")
                                for e in (a, b))
    (host_a, _, port_a), (host_b, _, port_b) = ha.rpartition(":"), hb.rpartition(":")
    same_host = host_a == host_b or (host_a in local and host_b in local)
    return pa == pb and port_a == port_b and same_host


def check_ros2_router(ros2: Ros2Section, z: ZenohSection, source: str) -> None:
    """ros2.router is another than the daemon's own endpoints, and allowed by the logins."""
    if not (ros2.enabled and ros2.router):
        return
    if z.users_file:
        raise ConfigError(f"ros2.router = {show(ros2.router)} with zenoh.users_file: the "
                          "daemon's access control cannot name a router it connects to; let "
                          "the router connect to the daemon, logging in as a user named in "
                          "zenoh.routers", key="ros2.router", source=source)
    for endpoint in z.listen:
        if _same_place(endpoint, ros2.router):
            raise ConfigError(f"ros2.router = {show(ros2.router)} is where the daemon itself "
                              f"listens (zenoh.listen {endpoint}); rmw_zenohd listens there "
                              "by default: give the daemon another, e.g. zenoh.listen = "
                              "[\"tcp/127.0.0.1:7448\"]", key="ros2.router", source=source)


def check_sim(sim: SimSection, motion: MotionSection, source: str) -> None:
    """Simulated time, and faults on demand from outside, are the in-process
    simulator's only: a real head's controller has neither."""
    if sim.time == "fast" and motion.backend != "sim":
        raise ConfigError(f'sim.time = "fast" runs the in-process simulator only; '
                          f'motion.backend = {show(motion.backend)} runs in real time',
                          key="sim.time", source=source)
    if sim.faults and motion.backend != "sim":
        raise ConfigError(f"sim.faults is the in-process simulator's fault socket; "
                          f"motion.backend = {show(motion.backend)} has none (a simulated "
                          "controller on a pty takes faults on headd sim's stdin)",
                          key="sim.faults", source=source)


def check_replay(replay: ReplaySection, motion: MotionSection, source: str) -> None:
    """The replay backend has a recording to play."""
    if motion.backend == "replay" and not replay.bag:
        raise ConfigError("motion.backend = \"replay\" needs replay.bag, a recording made "
                          "with headd record --images", key="replay.bag", source=source)
