"""The daemon's configuration: TOML, validated before anything is opened.

A file is given explicitly or the built-in default (the simulator) is used;
nothing is merged from the environment. Keys a file leaves out take the
defaults below — for the axes, geometry and camera, those of the chosen head
model preset — and ``headd config show`` prints the result in full. Every
error names the key, the value and what is allowed.
"""

from __future__ import annotations

import errno
import ipaddress
import json
import math
import os
import re
import stat
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from headd.drivers.model import (AXIS_NAMES, DEFAULT_POSITION_MARGIN_DEG, HEAD_MODEL_ALIASES,
                                 HEAD_MODELS, AxisSpec, HeadModel, head_model)
from headd.backends import MOTION_BACKENDS


class ConfigError(ValueError):
    """An invalid configuration; ``key`` is the dotted key at fault."""

    def __init__(self, message: str, key: str | None = None, source: str | None = None) -> None:
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{message}")
        self.key = key


MAX_FILE_BYTES = 1 << 20      # a config, users or password file is a few kB at most


def read_text_file(path: str | Path, limit: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text of a regular file of at most ``limit`` bytes. Anything else is an
    OSError whose ``strerror`` says what it is — never a wait on a FIFO without a writer,
    nor an endless read of a device such as ``/dev/zero``; bad bytes are a
    UnicodeDecodeError."""
    try:
        # Non-blocking, so that opening a FIFO does not wait for a writer.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY)
    except ValueError:
        raise OSError(errno.EINVAL, "the path holds a NUL byte") from None
    try:
        mode = os.fstat(fd).st_mode
    except OSError:
        os.close(fd)
        raise
    if not stat.S_ISREG(mode):
        os.close(fd)
        kind = ("a directory" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode)
                else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
                else "a socket" if stat.S_ISSOCK(mode) else "special")
        raise OSError(errno.EINVAL, f"it is {kind}, not a regular file")
    with os.fdopen(fd, "rb") as f:
        raw = f.read(limit + 1)
    if len(raw) > limit:
        raise OSError(errno.EFBIG, f"it is larger than {limit // 1024} KiB (the wrong file?)")
    return raw.decode("utf-8")


def _bad_byte(err: UnicodeDecodeError) -> str:
    line = err.object[:err.start].count(b"\n") + 1
    return f"byte 0x{err.object[err.start]:02x} on line {line}"


def read_secret(path: str, what: str) -> str:
    """The first line of a secret file (a password), or a ConfigError naming ``what``
    (the config key or option that gave the path) and why it could not be read."""
    try:
        return read_text_file(path).strip()
    except OSError as err:
        raise ConfigError(f"cannot read {what} {path}: {err.strerror or err}") from err
    except UnicodeDecodeError as err:
        raise ConfigError(f"cannot read {what} {path}: not UTF-8 text ({_bad_byte(err)})"
                          ) from None


@dataclass(frozen=True)
class Field:
    kind: type                     # int, float, str, bool or list (of ``item``)
    default: Any
    doc: str
    choices: tuple[Any, ...] | None = None
    low: float | None = None       # inclusive bounds unless *_open (for a list: its items)
    high: float | None = None
    low_open: bool = False
    min_abs: float | None = None   # a number's smallest magnitude (for a signed scale)
    pattern: str | None = None     # the whole string must match
    item: type | None = None       # a list's item type
    length: int | None = None      # a list's exact length
    max_items: int | None = None   # a list's longest length
    max_len: int = 4096            # a string's longest length (PATH_MAX)
    # A string's own check beyond the pattern: why it is not allowed, or None; ``what``
    # says what is allowed instead of the pattern.
    check: Callable[[str], str | None] | None = None
    what: str | None = None

    def item_field(self) -> "Field":
        """The field each item of a list is checked against."""
        return Field(self.item or str, None, "", low=self.low, high=self.high,
                     low_open=self.low_open, min_abs=self.min_abs, pattern=self.pattern,
                     max_len=self.max_len, check=self.check, what=self.what)

    def allowed(self) -> str:
        if self.kind is list:
            if self.length:
                count = f"{self.length} items"
            elif self.max_items is not None:
                count = f"at most {self.max_items} items"
            else:
                count = "items"
            return f"a list of {count}, each {self.item_field().allowed()}"
        if self.choices is not None:
            return "one of " + ", ".join(json.dumps(c) for c in self.choices)
        lo = "-inf" if self.low is None else f"{self.low:g}"
        hi = "inf" if self.high is None else f"{self.high:g}"
        if self.kind in (int, float):
            name = "an integer" if self.kind is int else "a number"
            text = f"{name} in {'(' if self.low_open else '['}{lo}, {hi}]"
            if self.min_abs is not None:
                text += f", at least {self.min_abs:g} in magnitude"
            return text
        if self.what:
            return self.what
        if self.pattern:
            return f"a string matching {self.pattern}"
        if self.kind is str:
            return f"a string of at most {self.max_len} printable characters"
        return "true or false"


BAUD_RATES = (9600, 19200, 38400, 57600, 115200, 230400)

# The link protocols of the Zenoh build headd runs on (serial and vsock are not built in):
# the network ones take HOST:PORT, unixsock-stream a socket path.
ZENOH_NETWORK_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")
ZENOH_PROTOCOLS = (*ZENOH_NETWORK_PROTOCOLS, "unixsock-stream")
MAX_ENDPOINTS = 16                 # per list: more is a mistake, not a deployment
_HOST_LABEL = re.compile(r"[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?")
_SUN_PATH_MAX = 107                # an AF_UNIX path, less its terminating NUL


def endpoint_problem(endpoint: str) -> str | None:
    """Why ``endpoint`` is not a Zenoh endpoint headd can use, or None.

    ``PROTOCOL/ADDRESS``, optionally followed by ``?metadata`` and ``#config`` as Zenoh
    writes them."""
    proto, sep, rest = endpoint.partition("/")
    if not sep:
        return "no PROTOCOL/ in front"
    if proto not in ZENOH_PROTOCOLS:
        return f"protocol {proto!r} is not one of {', '.join(ZENOH_PROTOCOLS)}"
    address = re.split(r"[?#]", rest, maxsplit=1)[0]
    if proto == "unixsock-stream":
        if not address.startswith("/") or len(address.encode()) > _SUN_PATH_MAX:
            return f"a unix socket needs an absolute path of at most {_SUN_PATH_MAX} bytes"
        return None
    host, sep, port = address.rpartition(":")
    if not sep or not host:
        return "no HOST:PORT"
    if not (port.isascii() and port.isdigit()) or not 1 <= int(port) <= 65535:
        return f"port {port!r} is not in 1-65535"
    if host.startswith("[") and host.endswith("]"):
        try:
            ipaddress.IPv6Address(host[1:-1])
        except ValueError:
            return f"host {host} is not an IPv6 address"
        return None
    if re.fullmatch(r"[0-9.]+", host):
        try:
            ipaddress.IPv4Address(host)
        except ValueError:
            return f"host {host!r} is not an IPv4 address"
        return None
    labels = host.split(".")
    if len(host) > 253 or not all(_HOST_LABEL.fullmatch(label) for label in labels):
        return f"host {host!r} is not a host name or address (an IPv6 address goes in [])"
    return None


ENDPOINT = ("a Zenoh endpoint PROTOCOL/HOST:PORT (PROTOCOL " + ", ".join(ZENOH_NETWORK_PROTOCOLS)
            + "; PORT 1-65535; an IPv6 HOST in []) or unixsock-stream//PATH")

SCHEMA: dict[str, dict[str, Field]] = {
    "head": {
        "name": Field(str, "sim", "the head's name: the {head} segment of every Zenoh key",
                      pattern=r"[A-Za-z0-9_-]{1,64}"),
        "model": Field(str, "kiel", "head model preset (axes, geometry, camera defaults): "
                       "\"kiel\" (Hansen & Sommer's head) or \"humanoid\" (the Interaction "
                       "Range head; \"seed001\" is an older name for it)",
                       choices=(*HEAD_MODELS, *HEAD_MODEL_ALIASES)),
    },
    "motion": {
        "backend": Field(str, "sim", "motion controller backend",
                         choices=tuple(MOTION_BACKENDS)),
        "port": Field(str, "", "serial device path or pyserial URL (spy://, socket://); "
                      "modbus over tcp: host:port"),
        "transport": Field(str, "rtu", "modbus: \"rtu\" (serial, port is a tty or URL) or "
                           "\"tcp\" (port is host:port)", choices=("rtu", "tcp")),
        "baudrate": Field(int, 115200, "serial line speed", choices=BAUD_RATES),
        "parity": Field(str, "E", "modbus rtu: parity (the AZ's factory setting is even; a "
                        "pseudo-terminal takes only N)", choices=("N", "E", "O")),
        "timeout_s": Field(float, 0.5, "longest wait for one reply, 0.01-60 s (a reply takes "
                           "a few ms at 115200 baud, tens of ms at 9600)", low=0.01, high=60.0),
        "retries": Field(int, 1, "re-sends of a request that is safe to repeat", low=0, high=5),
        "position_margin_deg": Field(float, DEFAULT_POSITION_MARGIN_DEG,
                                     "a position read back this far beyond a soft limit, "
                                     "or this much further than the axis's speed allows "
                                     "since the last read, cannot be true: a fault (axes "
                                     "stopped, the link recovered)", low=0.0, high=90.0),
    },
    "zenoh": {
        "mode": Field(str, "peer", "the daemon's Zenoh mode", choices=("peer", "client")),
        "listen": Field(list, ["tcp/127.0.0.1:7447"], "endpoints the daemon listens on (at "
                        f"most {MAX_ENDPOINTS})", item=str, max_items=MAX_ENDPOINTS,
                        max_len=256, check=endpoint_problem, what=ENDPOINT),
        "connect": Field(list, [], f"routers or peers to connect to (at most {MAX_ENDPOINTS})",
                         item=str, max_items=MAX_ENDPOINTS, max_len=256,
                         check=endpoint_problem, what=ENDPOINT),
        "users_file": Field(str, "", "Zenoh user/password dictionary (user:password lines); "
                            "when set, every session connecting to the daemon must log in "
                            "as one of its users, and none but the daemon may publish under "
                            "headd/<head>/**"),
        "operators": Field(list, [], "users of users_file who may call the commands "
                           "headd/<head>/cmd/<name>; the others may only subscribe (empty: "
                           "every user may)", item=str, max_items=256, max_len=256,
                           pattern=r"[^:\s]+"),
        "routers": Field(list, [], "users of users_file that are Zenoh routers connecting to "
                         "the daemon for their own clients: they may call commands, and "
                         "must enforce the rules themselves (headd config router-acl)",
                         item=str, max_items=256, max_len=256, pattern=r"[^:\s]+"),
        "user": Field(str, "", "the daemon's own login to routers and peers that ask for one"),
        "password_file": Field(str, "", "file holding the password of zenoh.user"),
    },
    "daemon": {
        "state_rate_hz": Field(float, 10.0, "rate of headd/<head>/state, 0.1-200 Hz (below, "
                               "a client would wait seconds to see a stop; above, the reads "
                               "crowd the serial line)", low=0.1, high=200.0),
        "explore_on_start": Field(bool, True, "explore the region as soon as it is up"),
        "azimuth": Field(list, [-55.0, 50.0], "region to explore, azimuth [deg]",
                         item=float, length=2, low=-180.0, high=180.0),
        "elevation": Field(list, [0.0, 0.0], "region to explore, elevation [deg]",
                           item=float, length=2, low=-90.0, high=90.0),
        "stall_limit_s": Field(float, 3.0, "a control loop silent this long has stalled: the "
                               "axes are stopped and the systemd watchdog is no longer fed; "
                               "0.25-60 s (the idle loop shows it is alive every 0.1 s)",
                               low=0.25, high=60.0),
        "reconnect_initial_s": Field(float, 0.1, "first wait before reopening a lost serial "
                                     "link (doubled after each failed attempt), 0.01-60 s",
                                     low=0.01, high=60.0),
        "reconnect_max_s": Field(float, 1.0, "longest wait between attempts to reopen it, "
                                 "0.01-600 s (the default 1 s: a link that comes back is "
                                 "taken back within about a second)", low=0.01, high=600.0),
    },
    "cameras": {
        "backend": Field(str, None, "stereo camera backend (default: sim with the sim motion "
                         "backend, else none: no vision, the daemon only moves and reports)",
                         choices=("sim", "v4l2", "none")),
        "scene": Field(str, "lab", "the simulated scene", choices=("lab", "plane", "blank")),
        "left": Field(str, "", "v4l2: the left camera, /dev/videoN or /dev/v4l/by-id/..."),
        "right": Field(str, "", "v4l2: the right camera"),
        "fourcc": Field(str, "MJPG", "v4l2: pixel format, set before the size ([camera] width "
                        "and height)", pattern=r"[A-Za-z0-9 ]{4}"),
        "fps": Field(float, 25.0, "v4l2: frame rate asked for, 1-500 (the vergence loop runs "
                     "at 25 Hz)", low=1.0, high=500.0),
    },
    "geometry": {
        "baseline_mm": Field(float, None, "distance between the vergence rotation centres, "
                             "10-2000 mm (a humanoid head has ~65)", low=10.0, high=2000.0),
        "optical_offset_mm": Field(float, None, "optical centre in front of the rotation "
                                   "centre, 0-200 mm", low=0.0, high=200.0),
    },
    "camera": {
        "width": Field(int, None, "image width [px]", low=16, high=8192),
        "height": Field(int, None, "image height [px]", low=15, high=8192),
        "focal_mm": Field(float, None, "focal length, 0.5-500 mm", low=0.5, high=500.0),
        "pixel_pitch_mm": Field(float, None, "pixel pitch, 0.0005-0.1 mm (sensors have "
                                "1-25 um)", low=0.0005, high=0.1),
    },
}

# How far each axis can sensibly turn either way: a pan turns at most half round, a tilt
# at most to straight up or down, and a vergence camera turned 60 deg inward already looks
# at its neighbour's housing.
AXIS_TRAVEL_DEG: dict[str, float] = {"pan": 180.0, "tilt": 90.0, "left_vergence": 60.0,
                                     "right_vergence": 60.0}

AXIS_FIELDS: dict[str, Field] = {
    "motor": Field(int, None, "controller motor number (trc: 1-32) / Modbus device id",
                   low=1, high=247),
    "counts_per_deg": Field(float, None, "encoder counts per degree (negative reverses), "
                            "1-1e7 in magnitude: an axis coarser than a degree a count "
                            "cannot verge", low=-1e7, high=1e7, min_abs=1.0),
    "min_deg": Field(float, None, "soft limit, low; within the axis's travel (pan +-180, "
                     "tilt +-90, vergence +-60)", low=-180.0, high=180.0),
    "max_deg": Field(float, None, "soft limit, high; within the axis's travel",
                     low=-180.0, high=180.0),
    "speed_deg_s": Field(float, None, "jog speed (and the largest allowed), 1-3600 deg/s "
                         "(slower, a homing would outlast its minute)", low=1.0, high=3600.0),
    "accel_deg_s2": Field(float, None, "jog acceleration (and the largest allowed), "
                          "1-1e6 deg/s^2", low=1.0, high=1e6),
}


def axis_fields(name: str) -> dict[str, Field]:
    """The fields of ``[axes.<name>]``: the soft limits within that axis's travel."""
    travel = AXIS_TRAVEL_DEG[name]
    return {**AXIS_FIELDS,
            "min_deg": replace(AXIS_FIELDS["min_deg"], low=-travel, high=travel),
            "max_deg": replace(AXIS_FIELDS["max_deg"], low=-travel, high=travel)}


@dataclass(frozen=True)
class HeadSection:
    name: str
    model: str


@dataclass(frozen=True)
class MotionSection:
    backend: str
    port: str
    transport: str
    baudrate: int
    parity: str
    timeout_s: float
    retries: int
    position_margin_deg: float = DEFAULT_POSITION_MARGIN_DEG


@dataclass(frozen=True)
class ZenohSection:
    mode: str
    listen: tuple[str, ...]
    connect: tuple[str, ...]
    users_file: str = ""
    operators: tuple[str, ...] = ()
    user: str = ""
    password_file: str = ""
    routers: tuple[str, ...] = ()


@dataclass(frozen=True)
class DaemonSection:
    state_rate_hz: float
    explore_on_start: bool
    azimuth: tuple[float, float]
    elevation: tuple[float, float]
    stall_limit_s: float = 3.0
    reconnect_initial_s: float = 0.1
    reconnect_max_s: float = 1.0


@dataclass(frozen=True)
class CamerasSection:
    backend: str
    scene: str
    left: str = ""
    right: str = ""
    fourcc: str = "MJPG"
    fps: float = 25.0


@dataclass(frozen=True)
class Config:
    head: HeadSection
    motion: MotionSection
    model: HeadModel
    source: str                       # the file, or "built-in default"
    zenoh: ZenohSection = ZenohSection("peer", ("tcp/127.0.0.1:7447",), ())
    daemon: DaemonSection = DaemonSection(10.0, True, (-55.0, 50.0), (0.0, 0.0))
    cameras: CamerasSection = CamerasSection("sim", "lab")

    def to_dict(self) -> dict[str, Any]:
        """The effective configuration, every key present, as TOML would hold it."""
        m = self.model
        return {
            "head": {"name": self.head.name, "model": self.head.model},
            "motion": {"backend": self.motion.backend, "port": self.motion.port,
                       "transport": self.motion.transport, "baudrate": self.motion.baudrate,
                       "parity": self.motion.parity, "timeout_s": self.motion.timeout_s,
                       "retries": self.motion.retries,
                       "position_margin_deg": self.motion.position_margin_deg},
            "zenoh": {"mode": self.zenoh.mode, "listen": list(self.zenoh.listen),
                      "connect": list(self.zenoh.connect), "users_file": self.zenoh.users_file,
                      "operators": list(self.zenoh.operators),
                      "routers": list(self.zenoh.routers), "user": self.zenoh.user,
                      "password_file": self.zenoh.password_file},
            "daemon": {"state_rate_hz": self.daemon.state_rate_hz,
                       "explore_on_start": self.daemon.explore_on_start,
                       "azimuth": list(self.daemon.azimuth),
                       "elevation": list(self.daemon.elevation),
                       "stall_limit_s": self.daemon.stall_limit_s,
                       "reconnect_initial_s": self.daemon.reconnect_initial_s,
                       "reconnect_max_s": self.daemon.reconnect_max_s},
            "cameras": {"backend": self.cameras.backend, "scene": self.cameras.scene,
                        "left": self.cameras.left, "right": self.cameras.right,
                        "fourcc": self.cameras.fourcc, "fps": self.cameras.fps},
            "geometry": {"baseline_mm": m.geometry.baseline_mm,
                         "optical_offset_mm": m.geometry.optical_offset_mm},
            "camera": {"width": m.camera.width, "height": m.camera.height,
                       "focal_mm": m.camera.focal_mm, "pixel_pitch_mm": m.camera.pixel_pitch_mm},
            "axes": {name: {k: getattr(m.axes[name], k) for k in AXIS_FIELDS}
                     for name in AXIS_NAMES},
        }


def default_config() -> Config:
    """The built-in default: the simulated Kiel head."""
    return parse_config({}, source="built-in default")


def load_config(path: str | Path | None) -> Config:
    """Read and validate ``path``, or return the built-in default for ``None``."""
    if path is None:
        return default_config()
    p = Path(path)
    try:
        text = read_text_file(p)
    except OSError as err:
        raise ConfigError(f"cannot read config file: {err.strerror or err}",
                          source=str(p)) from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"not UTF-8 text: {_bad_byte(err)}", source=str(p)) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"not valid TOML: {err}", source=str(p)) from err
    except RecursionError:
        raise ConfigError("not a config file: its arrays or tables are nested too deeply",
                          source=str(p)) from None
    return parse_config(data, source=str(p))


def parse_config(data: dict[str, Any], source: str = "<config>") -> Config:
    """Validate a parsed TOML document and build the typed configuration."""
    known = set(SCHEMA) | {"axes"}
    for section in data:
        if section not in known:
            raise ConfigError(f"unknown section [{section}]; allowed sections: "
                              f"{', '.join(sorted(known))}", key=section, source=source)
    values = {name: _section(data, name, fields, source) for name, fields in SCHEMA.items()}
    preset = head_model(values["head"]["model"])
    values["head"]["model"] = preset.name            # an alias is shown by the name it has
    model = _head_model(preset, values, data.get("axes", {}), source)
    motion = MotionSection(**values["motion"])
    _check_motion(motion, model, source)
    for key in ("azimuth", "elevation"):
        lo, hi = values["daemon"][key]
        if lo > hi:
            raise ConfigError(f"daemon.{key} = [{lo:g}, {hi:g}] is not in order (low, high)",
                              key=f"daemon.{key}", source=source)
    cam = values["cameras"]
    if cam["backend"] is None:
        cam = {**cam, "backend": "sim" if motion.backend == "sim" else "none"}
    cameras = CamerasSection(**cam)
    if cameras.backend == "v4l2":
        for side in ("left", "right"):
            if not getattr(cameras, side):
                raise ConfigError(f"cameras.{side} = \"\": the v4l2 backend needs both "
                                  "cameras, e.g. \"/dev/v4l/by-id/usb-...-video-index0\"",
                                  key=f"cameras.{side}", source=source)
        if cameras.left == cameras.right:
            raise ConfigError(f"cameras.right = {_show(cameras.right)} is also cameras.left: "
                              "each side needs its own device", key="cameras.right",
                              source=source)
    if cameras.backend == "sim" and motion.backend != "sim":
        raise ConfigError(f"cameras.backend = \"sim\" renders from the simulated axes and "
                          f"needs motion.backend = \"sim\", not {motion.backend!r}",
                          key="cameras.backend", source=source)
    z = values["zenoh"]
    _check_zenoh_access(z, source)
    d = values["daemon"]
    # One exchange may take its timeout for each try, and the resync after a bad one as
    # long again: a loop waiting on it is slow, not stalled.
    slowest_s = 2 * motion.timeout_s * (1 + motion.retries)
    if motion.backend != "sim" and d["stall_limit_s"] < slowest_s:
        raise ConfigError(f"daemon.stall_limit_s = {d['stall_limit_s']:g} is below "
                          f"{slowest_s:g} s, what one exchange with the controller may take "
                          f"(2 x motion.timeout_s x (1 + motion.retries)): a slow reply "
                          "would count as a stalled loop", key="daemon.stall_limit_s",
                          source=source)
    if d["reconnect_initial_s"] > d["reconnect_max_s"]:
        raise ConfigError(f"daemon.reconnect_initial_s = {d['reconnect_initial_s']:g} is above "
                          f"daemon.reconnect_max_s = {d['reconnect_max_s']:g}",
                          key="daemon.reconnect_initial_s", source=source)
    return Config(head=HeadSection(**values["head"]), motion=motion, model=model, source=source,
                  zenoh=ZenohSection(z["mode"], tuple(z["listen"]), tuple(z["connect"]),
                                     z["users_file"], tuple(z["operators"]), z["user"],
                                     z["password_file"], tuple(z["routers"])),
                  daemon=DaemonSection(d["state_rate_hz"], d["explore_on_start"],
                                       tuple(d["azimuth"]), tuple(d["elevation"]),
                                       d["stall_limit_s"], d["reconnect_initial_s"],
                                       d["reconnect_max_s"]),
                  cameras=cameras)


def read_users(path: str) -> list[str]:
    """The user names of a Zenoh user/password dictionary (``user:password`` lines)."""
    text = read_text_file(path)
    return [line.split(":", 1)[0].strip() for line in text.splitlines()
            if line.strip() and ":" in line]


def _check_zenoh_access(z: dict[str, Any], source: str) -> None:
    """The access-control keys agree with each other and with the users file."""
    for key in ("operators", "routers"):
        if z[key] and not z["users_file"]:
            raise ConfigError(f"zenoh.{key} needs zenoh.users_file: without logins Zenoh "
                              "cannot tell one session from another", key=f"zenoh.{key}",
                              source=source)
    if z["users_file"] and z["connect"]:
        # A session the daemon opens is not logged in on the daemon's side: its access
        # control could not tell the router from anyone, and would refuse it everything.
        raise ConfigError("zenoh.connect with zenoh.users_file: the daemon's access control "
                          "cannot name a router it connects to; let the router connect to "
                          "the daemon, logging in as a user named in zenoh.routers",
                          key="zenoh.connect", source=source)
    if z["users_file"]:
        try:
            users = read_users(z["users_file"])
        except (OSError, UnicodeDecodeError) as err:
            raise ConfigError(f"zenoh.users_file = {_show(z['users_file'])}: cannot read it "
                              f"({getattr(err, 'strerror', None) or err})",
                              key="zenoh.users_file", source=source) from err
        if not users:
            raise ConfigError(f"zenoh.users_file = {_show(z['users_file'])} holds no "
                              "user:password line", key="zenoh.users_file", source=source)
        for key in ("operators", "routers"):
            for name in z[key]:
                if name not in users:
                    raise ConfigError(f"zenoh.{key}: {_show(name)} is not a user of "
                                      f"{z['users_file']}; its users are {', '.join(users)}",
                                      key=f"zenoh.{key}", source=source)
    if bool(z["user"]) != bool(z["password_file"]):
        raise ConfigError("zenoh.user and zenoh.password_file go together: give both or "
                          "neither", key="zenoh.user" if not z["user"] else
                          "zenoh.password_file", source=source)
    if z["password_file"]:
        try:
            read_text_file(z["password_file"])
        except (OSError, UnicodeDecodeError) as err:
            raise ConfigError(f"zenoh.password_file = {_show(z['password_file'])}: cannot read "
                              f"it ({getattr(err, 'strerror', None) or err})",
                              key="zenoh.password_file", source=source) from err
def _check_motion(motion: MotionSection, model: HeadModel, source: str) -> None:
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
            raise ConfigError(f"motion.port = {_show(motion.port)}: with motion.transport = "
                              "\"tcp\" allowed is host:port, e.g. \"127.0.0.1:502\"",
                              key="motion.port", source=source)
    if motion.backend == "trc":
        for name, spec in model.axes.items():
            if spec.motor > 32:
                raise ConfigError(f"axes.{name}.motor = {spec.motor}: the trc controller's "
                                  "motors are 1-32", key=f"axes.{name}.motor", source=source)


def _section(data: dict[str, Any], name: str, fields: dict[str, Field], source: str,
             label: str | None = None) -> dict[str, Any]:
    label = label or name
    raw = data.get(name, {})
    if not isinstance(raw, dict):
        raise ConfigError(f"{label} must be a table [{label}], not {_show(raw)}", key=label,
                          source=source)
    for key in raw:
        if key not in fields:
            raise ConfigError(f"unknown key {label}.{key}; allowed keys in [{label}]: "
                              f"{', '.join(fields)}", key=f"{label}.{key}", source=source)
    return {key: (_check(f"{label}.{key}", raw[key], field, source) if key in raw
                  else field.default)
            for key, field in fields.items()}


def _check(key: str, value: Any, field: Field, source: str) -> Any:
    given = value

    def bad(why: str = "") -> ConfigError:
        return ConfigError(f"{key} = {_show(given)}{why}: allowed is {field.allowed()}",
                           key=key, source=source)

    if field.kind is list:
        if not isinstance(value, list) or (field.length is not None
                                           and len(value) != field.length):
            raise bad()
        if field.max_items is not None and len(value) > field.max_items:
            raise bad(f" ({len(value)} items)")
        item = field.item_field()
        return [_check(f"{key}[{i}]", v, item, source) for i, v in enumerate(value)]
    if field.kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad()
        value = float(value)
        if not math.isfinite(value):
            raise bad()
    elif field.kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad()
    elif not isinstance(value, field.kind):
        raise bad()
    if field.choices is not None and value not in field.choices:
        raise bad()
    if field.low is not None and (value < field.low or (field.low_open and value == field.low)):
        raise bad()
    if field.high is not None and value > field.high:
        raise bad()
    if field.min_abs is not None and abs(value) < field.min_abs:
        raise bad()
    if isinstance(value, str):
        if len(value) > field.max_len:
            raise bad(f" ({len(value)} characters)")
        if not value.isprintable():
            raise bad(" (a control character)")
        # fullmatch: re.match's $ would let a trailing newline through.
        if field.pattern is not None and not re.fullmatch(field.pattern, value):
            raise bad()
        if field.check is not None and (why := field.check(value)) is not None:
            raise bad(f": {why}")
    return value


def _show(value: Any, limit: int = 80) -> str:
    """A value as the file spelled it, cut short: an error message stays one line."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, str):
        text = json.dumps(value)
    elif isinstance(value, (int, float)):
        text = repr(value)
    elif isinstance(value, list):
        text = "[" + ", ".join(_show(v, limit) for v in value[:4]) + (
            ", ...]" if len(value) > 4 else "]")
    elif isinstance(value, dict):
        text = "{...}" if value else "{}"
    else:
        text = repr(value)
    return text if len(text) <= limit else text[:limit - 4] + " ..."


def _head_model(preset: HeadModel, values: dict[str, Any], axes_raw: Any,
                source: str) -> HeadModel:
    geo = {k: v for k, v in values["geometry"].items() if v is not None}
    cam = {k: v for k, v in values["camera"].items() if v is not None}
    if not isinstance(axes_raw, dict):
        raise ConfigError("axes must be a table of [axes.<name>] tables", key="axes",
                          source=source)
    axes: dict[str, AxisSpec] = {}
    for name in axes_raw:
        if name not in AXIS_NAMES:
            raise ConfigError(f"unknown axis [axes.{name}]; axes are {', '.join(AXIS_NAMES)}",
                              key=f"axes.{name}", source=source)
    for name in AXIS_NAMES:
        over = (_section(axes_raw, name, axis_fields(name), source, f"axes.{name}")
                if name in axes_raw else {})
        over = {k: v for k, v in over.items() if v is not None}
        spec = replace(preset.axes[name], **over)
        key = f"axes.{name}"
        if not spec.min_deg < spec.max_deg:
            raise ConfigError(f"{key}.min_deg = {spec.min_deg:g} is not below "
                              f"{key}.max_deg = {spec.max_deg:g}", key=f"{key}.min_deg",
                              source=source)
        axes[name] = spec
    motors = [a.motor for a in axes.values()]
    for name, spec in axes.items():
        if motors.count(spec.motor) > 1:
            others = [n for n, a in axes.items() if a.motor == spec.motor and n != name]
            raise ConfigError(f"axes.{name}.motor = {spec.motor} is also the motor of "
                              f"{', '.join(others)}: each axis needs its own motor",
                              key=f"axes.{name}.motor", source=source)
    return replace(preset, axes=axes, geometry=replace(preset.geometry, **geo),
                   camera=replace(preset.camera, **cam))


def to_toml(data: dict[str, Any]) -> str:
    """Write a config dictionary (scalars, and tables of scalars nested up to two deep)."""
    lines: list[str] = []

    def table(path: str, body: dict[str, Any]) -> None:
        scalars = {k: v for k, v in body.items() if not isinstance(v, dict)}
        if scalars or not body:
            lines.append(f"[{path}]")
            for k, v in scalars.items():
                lines.append(f"{k} = {_toml_value(v)}")
            lines.append("")
        for k, v in body.items():
            if isinstance(v, dict):
                table(f"{path}.{k}", v)

    for name, body in data.items():
        table(name, body)
    return "\n".join(lines)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)      # JSON string escapes are valid TOML basic strings
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")
