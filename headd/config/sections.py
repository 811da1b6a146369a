"""The sections of the configuration file, one frozen dataclass each: the one definition
of every key (type, default, allowed values, help), and :class:`Config`, the whole.

A class's docstring introduces its section in ``docs/config.md``, with the rules between
its keys (checked in :mod:`headd.config.checks`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

from headd.config.endpoints import ENDPOINT, MAX_ENDPOINTS, endpoint_problem
from headd.config.fields import Setting, section_dict, setting, settings_of
from headd.config.rosnames import name_problem
from headd.drivers.model import (
    DEFAULT_POSITION_MARGIN_DEG,
    HEAD_MODEL_ALIASES,
    HEAD_MODELS,
    HEAD_SHAPES,
    HeadModel,
)

SIM_TIMES = ("real", "fast")    # [sim] time: the wall clock, or simulated time

BAUD_RATES = (9600, 19200, 38400, 57600, 115200, 230400)
PRESET = "the head model preset's"    # a default of None in a preset section
CAMERA_OWN = "the camera's own"         # a camera control left out: not set
_USER_NAME = {"max_items": 256, "max_len": 256, "pattern": r"[^:\s]+"}
_ENDPOINTS = {"max_items": MAX_ENDPOINTS, "max_len": 256, "check": endpoint_problem,
              "what": ENDPOINT}
# A name another table registers (the backend table, the simulator's scenes): the config
# holds the string, and the assembly checks the name against the table
# (headd.backends.check_names), so that the config imports neither.
MOTION_BACKEND = {"what": "a motion backend's name (headd/backends.py)", "max_len": 64}
CAMERA_BACKEND = {"what": "a camera backend's name (headd/backends.py) or \"none\"",
                  "max_len": 64}
SCENE = {"what": "a simulated scene's name (headd/sim/scene.py)", "max_len": 64}
TEXTURE_SET = {"what": "a set of the simulated scenes' textures (headd/sim/scene.py)",
               "max_len": 64}


@dataclass(frozen=True)
class HeadSection:
    """Which head this is: its name on the bus, and the preset that gives the defaults of
    [axes.*], [geometry] and [camera]."""

    name: str = setting("sim", "the head's name: the {head} segment of every Zenoh key",
                        pattern=r"[A-Za-z0-9_-]{1,64}")
    model: str = setting("kiel", "head model preset (axes, geometry, camera defaults): "
                         "\"kiel\" (Hansen & Sommer's head) or \"humanoid\" (the Interaction "
                         "Range head; \"seed001\" is an older name for it)",
                         choices=(*HEAD_MODELS, *HEAD_MODEL_ALIASES))
    shape: str = setting("bisight-on-unisight", "the axes the head has: all four "
                         "(\"bisight-on-unisight\"), pan and tilt (\"unisight\": the base "
                         "alone, zero or one camera) or the two vergences (\"bisight\": the "
                         "vergence head on a fixed mount); [axes.*] of an axis it has not is "
                         "refused, and that axis is taken as fixed at 0",
                         choices=tuple(HEAD_SHAPES))


@dataclass(frozen=True)
class MotionSection:
    """The motion controller and the line to it. The trc and modbus backends need
    motion.port (with motion.transport = "tcp": host:port); the trc controller's motors
    are 1-32."""

    backend: str = setting("sim", "motion controller backend", **MOTION_BACKEND)
    port: str = setting("", "serial device path or pyserial URL (spy://, socket://); "
                        "modbus over tcp: host:port")
    dialect: str = setting("", "trc: the controller's dialect, a TOML file of its command "
                           "forms, reply patterns and error codes (docs/dialect.md), read and "
                           "checked with the config; headd sim --config serves it too. Empty: "
                           "the built-in PMAC dialect (headd/drivers/pmac.toml)")
    transport: str = setting("rtu", "modbus: \"rtu\" (serial, port is a tty or URL) or "
                             "\"tcp\" (port is host:port)", choices=("rtu", "tcp"))
    baudrate: int = setting(115200, "serial line speed", choices=BAUD_RATES)
    parity: str = setting("E", "modbus rtu: parity (the AZ's factory setting is even; a "
                          "pseudo-terminal takes only N)", choices=("N", "E", "O"))
    timeout_s: float = setting(0.5, "longest wait for one reply, 0.01-60 s (a reply takes "
                               "a few ms at 115200 baud, tens of ms at 9600)",
                               low=0.01, high=60.0)
    retries: int = setting(1, "re-sends of a request that is safe to repeat", low=0, high=5)
    position_margin_deg: float = setting(DEFAULT_POSITION_MARGIN_DEG,
                                         "a position read back this far beyond a soft limit, "
                                         "or this much further than the axis's speed allows "
                                         "since the last read, cannot be true: a fault (axes "
                                         "stopped, the link recovered)", low=0.0, high=90.0)


@dataclass(frozen=True)
class ZenohSection:
    """The daemon's Zenoh session and who may use it. zenoh.users_file, when given, is a
    readable file with at least one user:password line; zenoh.operators and zenoh.routers
    need it, and name users of it; with it the daemon does not connect (zenoh.connect is
    empty): a router connects to the daemon. zenoh.user and zenoh.password_file (a
    readable file) go together."""

    mode: str = setting("peer", "the daemon's Zenoh mode", choices=("peer", "client"))
    listen: tuple[str, ...] = setting(("tcp/127.0.0.1:7447",), "endpoints the daemon listens "
                                      f"on (at most {MAX_ENDPOINTS}; headd run --listen "
                                      "gives others instead)", **_ENDPOINTS)
    connect: tuple[str, ...] = setting((), "routers or peers to connect to (at most "
                                       f"{MAX_ENDPOINTS}; headd run --connect gives others "
                                       "instead)", **_ENDPOINTS)
    users_file: str = setting("", "Zenoh user/password dictionary (user:password lines); "
                              "when set, every session connecting to the daemon must log in "
                              "as one of its users, and none but the daemon may publish under "
                              "headd/<head>/**")
    operators: tuple[str, ...] = setting((), "users of users_file who may call the commands "
                                         "headd/<head>/cmd/<name>; the others may only "
                                         "subscribe (empty: every user may)", **_USER_NAME)
    routers: tuple[str, ...] = setting((), "users of users_file that are Zenoh routers "
                                       "connecting to the daemon for their own clients: they "
                                       "may call commands, and must enforce the rules "
                                       "themselves (headd config router-acl)", **_USER_NAME)
    user: str = setting("", "the daemon's own login to routers and peers that ask for one")
    password_file: str = setting("", "file holding the password of zenoh.user")


@dataclass(frozen=True)
class DaemonSection:
    """The daemon at work: its state rate, the region it explores, stall detection and
    reconnection. azimuth and elevation are (low, high); with a real controller
    stall_limit_s is at least what one exchange may take, 2 x motion.timeout_s x
    (1 + motion.retries); reconnect_initial_s is at most reconnect_max_s."""

    state_rate_hz: float = setting(10.0, "rate of headd/<head>/state, 0.1-200 Hz (below, a "
                                   "client would wait seconds to see a stop; above, the "
                                   "reads crowd the serial line)", low=0.1, high=200.0)
    explore_on_start: bool = setting(True, "explore the region as soon as it is up")
    azimuth: tuple[float, float] = setting((-55.0, 50.0), "region to explore, azimuth [deg]",
                                           low=-180.0, high=180.0)
    elevation: tuple[float, float] = setting((0.0, 0.0), "region to explore, elevation [deg]",
                                             low=-90.0, high=90.0)
    stall_limit_s: float = setting(3.0, "a control loop silent this long has stalled: the "
                                   "axes are stopped and the systemd watchdog is no longer "
                                   "fed; 0.25-60 s (the idle loop shows it is alive every "
                                   "0.1 s)", low=0.25, high=60.0)
    reconnect_initial_s: float = setting(0.1, "first wait before reopening a lost serial "
                                         "link (doubled after each failed attempt), 0.01-60 s",
                                         low=0.01, high=60.0)
    reconnect_max_s: float = setting(1.0, "longest wait between attempts to reopen it, "
                                     "0.01-600 s (the default 1 s: a link that comes back is "
                                     "taken back within about a second)", low=0.01, high=600.0)


@dataclass(frozen=True)
class CamerasSection:
    """The stereo cameras. The v4l2 backend needs cameras.left and cameras.right, two
    different devices; the sim backend needs motion.backend = "sim". The controls
    (auto_exposure, exposure, gain, auto_white_balance, white_balance) are set alike on
    both v4l2 cameras at each opening and read back (status shows what each kept; the
    other backends take none); a key left out leaves the camera's own. cameras.exposure
    needs cameras.auto_exposure = false and is at most a frame period at cameras.fps;
    cameras.white_balance needs cameras.auto_white_balance = false; publish_hz is at most fps."""

    backend: str | None = setting(None, "stereo camera backend (default: sim with the sim "
                                  "motion backend, else none: no vision, the daemon only "
                                  "moves and reports)",
                                  derived="sim with motion.backend = \"sim\", replay with "
                                  "\"replay\", else none", **CAMERA_BACKEND)
    scene: str = setting("lab", "the simulated scene (board: headd calibrate head's target, "
                         "standing 1 m ahead of the base)", **SCENE)
    left: str = setting("", "v4l2: the left camera, /dev/videoN or /dev/v4l/by-id/...")
    right: str = setting("", "v4l2: the right camera")
    fourcc: str = setting("MJPG", "v4l2: pixel format, set before the size ([camera] width "
                          "and height)", pattern=r"[A-Za-z0-9 ]{4}")
    fps: float = setting(25.0, "frame rate, 1-500: asked of the v4l2 cameras, or the one the "
                         "sim cameras run at; the vergence loop runs at it (one cycle a "
                         "frame)", low=1.0, high=500.0)
    max_skew_s: float | None = setting(None, "the furthest apart a pair's two images may be, "
                                       "0.0001-1 s: a pair further apart is dropped (counted "
                                       "in status) and the next one taken; 10 in a row are "
                                       "an error", low=0.0001, high=1.0,
                                       derived="one frame period at cameras.fps")
    auto_exposure: bool | None = setting(None, "v4l2: automatic exposure (true: V4L2 "
                                         "exposure_auto 3, aperture priority) or manual "
                                         "(false: 1)", derived=CAMERA_OWN)
    exposure: int | None = setting(None, "v4l2: exposure time in V4L2's units of 100 us "
                                   "(exposure_time_absolute), 1-10000", low=1, high=10000,
                                   derived=CAMERA_OWN)
    gain: int | None = setting(None, "v4l2: gain in the camera's own units, 0-65535 (UVC's "
                               "range; a camera's own is narrower: v4l2-ctl -d DEVICE -L)",
                               low=0, high=65535, derived=CAMERA_OWN)
    auto_white_balance: bool | None = setting(None, "v4l2: automatic white balance (true) "
                                              "or fixed (false)", derived=CAMERA_OWN)
    white_balance: int | None = setting(None, "v4l2: white balance colour temperature, "
                                        "1000-15000 K", low=1000, high=15000,
                                        derived=CAMERA_OWN)
    publish_hz: float = setting(2.0, "rate of each camera's JPEG on headd/<head>/camera/left "
                                "and camera/right, 0-100 Hz (0: none; at most the frame "
                                "rate, cameras.fps)", low=0.0, high=100.0)
    jpeg_quality: int = setting(85, "those JPEGs' quality, 10-100", low=10, high=100)


@dataclass(frozen=True)
class SimSection:
    """The simulated head (motion.backend = "sim", and `headd sim`): which physical unit it
    is. Unit 0 is the ideal head, exactly the head model; unit N >= 1 is a unit drawn from
    seed N with its own camera intrinsics, lens distortion, mounting, encoder zeros,
    photometry, noise and frame latency, within the tolerances docs/simulator.md gives.
    `headd sim truth --unit N` prints what the unit truly is."""

    unit: int = setting(0, "the simulated unit: 0 the ideal head, N >= 1 one drawn from seed "
                        "N (0-1000000)", low=0, high=1000000)
    textures: str = setting("procedural", "the simulated scenes' textures: \"procedural\" "
                            "(noise, posters, wood grain made from the seed) or \"photos\" "
                            "(crops of the real photographs of the opencv-doc package, "
                            "apt install opencv-doc; docs/calibration.md, \"The closed loop "
                            "on real photographs\")", **TEXTURE_SET)
    time: str = setting("real", "the in-process simulator's time: \"real\" (the wall clock) "
                        "or \"fast\" (simulated time at the wall clock's pace that leaps "
                        "over the waits: the head's moves, settling and frames take no "
                        "waiting, computing takes what it takes; for headd run on the "
                        "simulator in tests and scripts. The experiments, explore --scene "
                        "and the calibrations on --unit run on lockstep time always)",
                        choices=SIM_TIMES)
    faults: str = setting("", "a Unix socket (its path, made mode 0600 when the head opens) "
                          "on which the in-process simulator takes the fault commands of "
                          "headd sim from outside headd run, one a line, one JSON answer a "
                          "line; of them it simulates disconnect, reset, none and status (docs/"
                          "deployment.md, \"Faults on demand\"). Empty: none. Only with "
                          "motion.backend = \"sim\"", max_len=107)


@dataclass(frozen=True)
class GeometrySection:
    """The head's geometry; a key left out is the head model preset's."""

    PRESET_PART: ClassVar[str] = "geometry"      # the HeadModel attribute it overrides

    baseline_mm: float | None = setting(None, "distance between the vergence rotation "
                                        "centres, 10-2000 mm (a humanoid head has ~65)",
                                        low=10.0, high=2000.0, derived=PRESET)
    optical_offset_mm: float | None = setting(None, "optical centre in front of the rotation "
                                              "centre, 0-200 mm", low=0.0, high=200.0,
                                              derived=PRESET)


@dataclass(frozen=True)
class CameraSection:
    """The intrinsics both cameras share; a key left out is the head model preset's."""

    PRESET_PART: ClassVar[str] = "camera"

    width: int | None = setting(None, "image width [px]", low=16, high=8192, derived=PRESET)
    height: int | None = setting(None, "image height [px]", low=15, high=8192, derived=PRESET)
    focal_mm: float | None = setting(None, "focal length, 0.5-500 mm", low=0.5, high=500.0,
                                     derived=PRESET)
    pixel_pitch_mm: float | None = setting(None, "pixel pitch, 0.0005-0.1 mm (sensors have "
                                           "1-25 um)", low=0.0005, high=0.1, derived=PRESET)


@dataclass(frozen=True)
class CalibrationSection:
    """The cameras' calibration, made by headd calibrate cameras --out
    (docs/calibration.md). A file given is read when the head is assembled (and by headd
    config check, before headd run moves anything), and is of this head (head.name), head
    model (head.model) and image size ([camera] width and height); headd run
    --calibration and headd explore --calibration stand in for it."""

    file: str = setting("", "the calibration file, through which every frame is remapped "
                        "to the nominal pinhole camera of [camera]. Empty: the cameras are "
                        "taken to be that nominal camera (headd run says so at start)")


@dataclass(frozen=True)
class ReplaySection:
    """A recording played back as the head: motion.backend = "replay" and cameras.backend
    = "replay" read replay.bag (headd record --images), its frames and the joint angles
    at each, the motion read-only, on the recording's own time; they run under headd
    explore (which --replay BAG sets up), not the daemon."""

    bag: str = setting("", "the recording the replay backends play (a bag directory)")


def _namespace_problem(value: str) -> str | None:
    return None if value == "" else name_problem(value)


def _router_problem(value: str) -> str | None:
    return None if value == "" else endpoint_problem(value)


@dataclass(frozen=True)
class Ros2Section:
    """ROS 2 on the same Zenoh bus (docs/messages.md, "ROS 2"): with enabled, the daemon
    is also a ROS 2 node as rmw_zenoh (ROS 2 Jazzy's Zenoh middleware) declares one, and
    publishes its joints, depth points and map, its frames (/tf, /tf_static) and its
    cameras' images, which ROS 2 tools on the same Zenoh network list and read with no
    bridge. namespace defaults to /headd/<head.name>, which needs a head name that is a
    ROS name (letters, digits, _; no leading digit)."""

    enabled: bool = setting(False, "publish the ROS 2 topics too")
    domain_id: int = setting(0, "the ROS domain (ROS_DOMAIN_ID of the ROS 2 tools), 0-232",
                             low=0, high=232)
    namespace: str = setting("", "the node's namespace; empty: /headd/<head.name>",
                             max_len=256, check=_namespace_problem,
                             what="an absolute ROS name like /headd/kiel, or empty")
    image_rate_hz: float = setting(5.0, "rate of each camera's compressed image and "
                                   "camera_info, 0-100 Hz (0: none; at most the frame rate, "
                                   "cameras.fps)", low=0.0, high=100.0)
    jpeg_quality: int = setting(90, "the compressed images' JPEG quality, 10-100", low=10,
                                high=100)
    router: str = setting("", "the ROS 2 graph's Zenoh router (rmw_zenohd, e.g. "
                          "tcp/localhost:7447) the daemon connects to as one of its peers, "
                          "besides zenoh.connect; empty: none, the ROS 2 tools connect to the "
                          "daemon (zenoh.listen, whose default port is rmw_zenohd's: move it "
                          "when one runs)", max_len=256, check=_router_problem,
                          what=f"{ENDPOINT}, or empty")


@dataclass(frozen=True)
class AxisSection:
    """One axis, [axes.<name>] for each of pan, tilt, left_vergence and right_vergence: its
    wiring, units and limits; a key left out is the head model preset's. min_deg is below
    max_deg, and each axis has its own motor."""

    motor: int | None = setting(None, "controller motor number (trc: 1-32) / Modbus device id",
                                low=1, high=247, derived=PRESET)
    counts_per_deg: float | None = setting(None, "encoder counts per degree (negative "
                                           "reverses), 1-1e7 in magnitude: an axis coarser "
                                           "than a degree a count cannot verge",
                                           low=-1e7, high=1e7, min_abs=1.0, derived=PRESET)
    min_deg: float | None = setting(None, "soft limit, low; within the axis's travel (pan "
                                    "+-180, tilt +-90, vergence +-60)", low=-180.0, high=180.0,
                                    derived=PRESET)
    max_deg: float | None = setting(None, "soft limit, high; within the axis's travel",
                                    low=-180.0, high=180.0, derived=PRESET)
    speed_deg_s: float | None = setting(None, "jog speed (and the largest allowed), 1-3600 "
                                        "deg/s (slower, a homing would outlast its minute)",
                                        low=1.0, high=3600.0, derived=PRESET)
    accel_deg_s2: float | None = setting(None, "jog acceleration (and the largest allowed), "
                                         "1-1e6 deg/s^2", low=1.0, high=1e6, derived=PRESET)


# How far each axis can sensibly turn either way: a pan turns at most half round, a tilt
# at most to straight up or down, and a vergence camera turned 60 deg inward already looks
# at its neighbour's housing.
AXIS_TRAVEL_DEG: dict[str, float] = {"pan": 180.0, "tilt": 90.0, "left_vergence": 60.0,
                                     "right_vergence": 60.0}


def axis_settings(name: str) -> dict[str, Setting]:
    """The keys of ``[axes.<name>]``: the soft limits within that axis's travel."""
    travel = AXIS_TRAVEL_DEG[name]
    keys = settings_of(AxisSection)
    return {**keys, "min_deg": replace(keys["min_deg"], low=-travel, high=travel),
            "max_deg": replace(keys["max_deg"], low=-travel, high=travel)}


# The tables of the file, in the order `headd config show` writes them (then [axes.*]).
SECTIONS: dict[str, type] = {"head": HeadSection, "motion": MotionSection,
                             "zenoh": ZenohSection, "daemon": DaemonSection,
                             "cameras": CamerasSection, "sim": SimSection,
                             "geometry": GeometrySection, "camera": CameraSection,
                             "calibration": CalibrationSection, "ros2": Ros2Section,
                             "replay": ReplaySection}


@dataclass(frozen=True)
class Config:
    """The validated configuration: its own sections, and the head model (the preset with
    [axes.*], [geometry] and [camera] applied)."""

    head: HeadSection
    motion: MotionSection
    model: HeadModel
    source: str                       # the file, or "built-in default"
    zenoh: ZenohSection = field(default_factory=ZenohSection)
    daemon: DaemonSection = field(default_factory=DaemonSection)
    cameras: CamerasSection = field(default_factory=lambda: CamerasSection(backend="sim"))
    calibration: CalibrationSection = field(default_factory=CalibrationSection)
    sim: SimSection = field(default_factory=SimSection)
    ros2: Ros2Section = field(default_factory=Ros2Section)
    replay: ReplaySection = field(default_factory=ReplaySection)

    def section(self, name: str) -> Any:
        """What holds the effective values of table ``name``: its section, or the part of
        the head model it overrides."""
        part = getattr(SECTIONS[name], "PRESET_PART", None)
        return getattr(self.model, part) if part else getattr(self, name)

    def to_dict(self) -> dict[str, Any]:
        """The effective configuration, every key present, as TOML would hold it."""
        out = {name: section_dict(cls, self.section(name)) for name, cls in SECTIONS.items()}
        out["axes"] = {name: section_dict(AxisSection, spec)
                       for name, spec in self.model.axes.items()}
        return out
