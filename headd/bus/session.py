"""A Zenoh session as headd opens one: its settings, its limits, and its errors.

Multicast scouting is off and the scouting delay 0: a session reaches only the endpoints
it is given. The daemon's session also takes in at most one batch from any message and
runs under the access control of :mod:`headd.bus.access`.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field

import zenoh

from headd.bus.access import access_control
from headd.config import ZenohSection, read_users


@dataclass(frozen=True)
class BusSettings:
    """Where a session listens and connects, and what it is let do. ``listen`` not given:
    a peer's is the daemon's default ([zenoh] listen, 7447), a client's nowhere (a tool
    beside another Zenoh program on 7447, a daemon or ROS 2's router, must still open)."""

    mode: str = ZenohSection().mode                 # the daemon's defaults ([zenoh])
    listen: tuple[str, ...] | None = None           # None: by the mode, as said above
    connect: tuple[str, ...] = ZenohSection().connect
    queue_size: int = 256
    users_file: str = ""                 # sessions connecting must log in as one of these
    operators: tuple[str, ...] = ()      # ... and only these may call commands (empty: all)
    routers: tuple[str, ...] = ()        # ... and these routers, for their own clients
    published: tuple[str, ...] = ()      # ... which receive these keys too (ROS 2's)
    services: tuple[str, ...] = ()       # ... and the commanders query these (ROS 2's)
    inputs: tuple[str, ...] = ()         # ... and put on these (ROS 2's command topics)
    connect_timeout_s: float = 2.0       # a client: how long it tries to reach the endpoint
    user: str = ""                       # this session's own login, where one is asked for
    password: str = field(default="", repr=False)

    def __post_init__(self) -> None:
        if self.listen is None:
            default = () if self.mode == "client" else ZenohSection().listen
            object.__setattr__(self, "listen", default)


# What the daemon's session takes in from any one message: a command is a few dozen bytes
# (messages.MAX_PAYLOAD_BYTES); Zenoh's default is 1 GiB. A message larger than one batch
# (64 KiB) comes in fragments, and Zenoh drops it as soon as they pass this, before the
# whole of it is held. Shared memory is off: the payloads of a local client went through
# it, past this limit (measured: every large message after the first).
MAX_MESSAGE_BYTES = 65536


class BusError(RuntimeError):
    """The bus could not be opened or reached."""


def session_config(settings: BusSettings) -> zenoh.Config:
    """Multicast scouting off, no scouting delay: only the endpoints given."""
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps(settings.mode))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/delay", "0")
    cfg.insert_json5("listen/endpoints", json.dumps(list(settings.listen)))
    cfg.insert_json5("connect/endpoints", json.dumps(list(settings.connect)))
    if settings.mode == "client":
        # A client tool should say at once that nothing answers, not wait forever.
        cfg.insert_json5("connect/timeout_ms", str(round(settings.connect_timeout_s * 1000)))
        cfg.insert_json5("connect/exit_on_failure", "true")
        # Tried again every 0.1-0.5 s while it waits (Zenoh's default backs off to 4 s): a
        # client waiting for a daemon to come up is there within 0.5 s of it.
        cfg.insert_json5("connect/retry", json.dumps(
            {"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 2}))
    usrpwd: dict[str, str] = {}
    if settings.user:
        usrpwd.update(user=settings.user, password=settings.password)
    if settings.users_file:
        usrpwd["dictionary_file"] = settings.users_file
    if usrpwd:
        cfg.insert_json5("transport/auth/usrpwd", json.dumps(usrpwd))
    return cfg


def open_session(settings: BusSettings, prefix: str | None = None) -> zenoh.Session:
    """A session; with ``prefix`` (the daemon's), with the daemon's limits on what it
    takes in and under its access control."""
    cfg = session_config(settings)
    if prefix is not None:
        cfg.insert_json5("transport/link/rx/max_message_size", str(MAX_MESSAGE_BYTES))
        cfg.insert_json5("transport/shared_memory/enabled", "false")
    if prefix is not None and settings.users_file:
        acl = access_control(prefix, read_users(settings.users_file), settings.operators,
                             settings.routers, settings.published, settings.services,
                             settings.inputs)
        cfg.insert_json5("access_control", json.dumps(acl))
    try:
        return zenoh.open(cfg)
    except zenoh.ZError as err:
        where = ", ".join(settings.connect or settings.listen) or "no endpoint"
        # Zenoh's message ends with the place in its own source: not for people.
        reason = re.sub(r"\s+at /\S*$", "", str(err).strip().splitlines()[0])
        raise BusError(f"cannot open a Zenoh session on {where}: {reason}") from err
