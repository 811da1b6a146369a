"""headd on Zenoh: publishers, command queryables, the liveliness token (docs/messages.md).

Zenoh stays behind this module. Publishing never blocks the caller: a sample goes into
a bounded queue that a thread of its own drains into Zenoh (when the queue is full the
oldest sample goes, and is counted). A command arrives on a Zenoh thread; its handler
returns the reply body or raises :class:`CommandError`, which becomes an error reply.
"""

from __future__ import annotations

import json
import logging
import queue
import re
import threading
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any

import zenoh

from headd.config import read_users
from headd.messages import (COMMANDS, CommandError, check_size, encode, error_message,
                            parse_payload, reply_message, shorten)

log = logging.getLogger(__name__)

Handler = Callable[[dict[str, Any]], dict[str, Any]]


@dataclass(frozen=True)
class BusSettings:
    mode: str = "peer"
    listen: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    connect: tuple[str, ...] = ()
    queue_size: int = 256
    users_file: str = ""                 # sessions connecting must log in as one of these
    operators: tuple[str, ...] = ()      # ... and only these may call commands (empty: all)
    routers: tuple[str, ...] = ()        # ... and these routers, for their own clients
    user: str = ""                       # this session's own login, where one is asked for
    password: str = field(default="", repr=False)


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
        cfg.insert_json5("connect/timeout_ms", "2000")
        cfg.insert_json5("connect/exit_on_failure", "true")
    usrpwd: dict[str, str] = {}
    if settings.user:
        usrpwd.update(user=settings.user, password=settings.password)
    if settings.users_file:
        usrpwd["dictionary_file"] = settings.users_file
    if usrpwd:
        cfg.insert_json5("transport/auth/usrpwd", json.dumps(usrpwd))
    return cfg


def access_control(prefix: str, users: list[str], operators: tuple[str, ...],
                   routers: tuple[str, ...] = ()) -> dict[str, Any]:
    """Zenoh's ACL for the daemon: an allow-list on a default of deny.

    Zenoh refuses a session that does not log in (usrpwd), so every session that connects
    to the daemon has a user name. Every user may subscribe, ask for liveliness and
    receive what the daemon publishes under ``{prefix}/**``; the commanders — the
    ``operators`` (every user when there are none) and the ``routers``, which log in to
    the daemon for their own clients — may also query the exact command keys and get the
    replies. Nothing else passes: no one publishes, deletes, declares a queryable or a
    liveliness token into the daemon. A rule matches a message whose key expression it
    includes, so an allow on exact keys lets no wildcard query through (a deny rule would
    have let through every wildcard it does not include)."""
    commanders = [u for u in users if u in operators or u in routers] if operators else users
    commands = [f"{prefix}/cmd/{name}" for name in COMMANDS]
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": [
            {"id": "observe", "permission": "allow", "flows": ["ingress"],
             "messages": ["declare_subscriber", "declare_liveliness_subscriber",
                          "liveliness_query"], "key_exprs": ["**"]},
            {"id": "publications", "permission": "allow", "flows": ["egress"],
             "messages": ["put", "liveliness_token"], "key_exprs": [f"{prefix}/**"]},
            {"id": "commands", "permission": "allow", "flows": ["ingress"],
             "messages": ["query"], "key_exprs": commands},
            {"id": "replies", "permission": "allow", "flows": ["egress"],
             "messages": ["reply", "declare_queryable"], "key_exprs": commands},
        ],
        "subjects": [{"id": "users", "usernames": list(users)},
                     {"id": "commanders", "usernames": list(commanders)}],
        "policies": [{"rules": ["observe", "publications"], "subjects": ["users"]},
                     {"rules": ["commands", "replies"], "subjects": ["commanders"]}],
    }


def router_access_control(users: list[str], operators: tuple[str, ...],
                          routers: tuple[str, ...] = ()) -> dict[str, Any]:
    """Zenoh's ACL for a router that logs in to the daemon as one of ``routers`` and
    serves clients who log in to it with the daemon's users file.

    The router's link to the daemon is one it opened, so the daemon is not logged in on
    the router's side and no subject can name it: this ACL allows by default and denies
    what each logged-in user must not do, on ``**`` (a deny rule catches only the key
    expressions it includes): no user publishes, deletes, declares a queryable or a
    liveliness token (no one can pose as the daemon), and only the operators (everyone
    when there are none) query. The daemon's own ACL and its refusal of any query that is
    not exactly one command key do the rest. A user of the router's dictionary that is
    not in ``users`` would not be held by these rules."""
    observers = [u for u in users if u not in operators and u not in routers]
    rules: list[dict[str, Any]] = [
        {"id": "no-publishing", "permission": "deny", "flows": ["ingress"],
         "messages": ["put", "delete", "declare_queryable", "liveliness_token"],
         "key_exprs": ["**"]}]
    subjects: list[dict[str, Any]] = [{"id": "users", "usernames": list(users)}]
    policies: list[dict[str, Any]] = [{"rules": ["no-publishing"], "subjects": ["users"]}]
    if operators and observers:
        rules.append({"id": "no-commands", "permission": "deny", "flows": ["ingress"],
                      "messages": ["query"], "key_exprs": ["**"]})
        subjects.append({"id": "observers", "usernames": observers})
        policies.append({"rules": ["no-commands"], "subjects": ["observers"]})
    return {"enabled": True, "default_permission": "allow", "rules": rules,
            "subjects": subjects, "policies": policies}


def open_session(settings: BusSettings, prefix: str | None = None) -> zenoh.Session:
    """A session; with ``prefix`` (the daemon's), with the daemon's limits on what it
    takes in and under its access control."""
    cfg = session_config(settings)
    if prefix is not None:
        cfg.insert_json5("transport/link/rx/max_message_size", str(MAX_MESSAGE_BYTES))
        cfg.insert_json5("transport/shared_memory/enabled", "false")
    if prefix is not None and settings.users_file:
        acl = access_control(prefix, read_users(settings.users_file), settings.operators,
                             settings.routers)
        cfg.insert_json5("access_control", json.dumps(acl))
    try:
        return zenoh.open(cfg)
    except zenoh.ZError as err:
        where = ", ".join(settings.connect or settings.listen) or "no endpoint"
        # Zenoh's message ends with the place in its own source: not for people.
        reason = re.sub(r"\s+at /\S*$", "", str(err).strip().splitlines()[0])
        raise BusError(f"cannot open a Zenoh session on {where}: {reason}") from err


@dataclass
class Bus:
    """The daemon's side: ``headd/{head}/...``."""

    head: str
    settings: BusSettings = field(default_factory=BusSettings)

    def __post_init__(self) -> None:
        self.prefix = f"headd/{self.head}"
        self.session: zenoh.Session | None = None
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._queryables: list[zenoh.Queryable] = []
        self._token: zenoh.LivelinessToken | None = None
        self._queue: queue.Queue[tuple[str, bytes] | None] = queue.Queue(self.settings.queue_size)
        self._sender: threading.Thread | None = None
        self.dropped = 0
        self.sent = 0
        self.commands = 0        # queries that reached a handler
        self.refused = 0         # queries refused before one: not a command key, bad payload

    def open(self) -> None:
        self.session = open_session(self.settings, self.prefix)
        for topic in ("state", "vergence", "depth/point", "depth/map"):
            self._publishers[topic] = self.session.declare_publisher(
                f"{self.prefix}/{topic}", encoding=zenoh.Encoding.APPLICATION_JSON)
        self._sender = threading.Thread(target=self._drain, name="headd-bus", daemon=True)
        self._sender.start()
        self._token = self.session.liveliness().declare_token(f"{self.prefix}/alive")

    def serve(self, handlers: dict[str, Handler]) -> None:
        """Declare ``cmd/<name>`` for each handler."""
        assert self.session is not None
        for name, handler in handlers.items():
            self._queryables.append(self.session.declare_queryable(
                f"{self.prefix}/cmd/{name}", self._answerer(name, handler)))

    def _answerer(self, name: str, handler: Handler) -> Callable[[zenoh.Query], None]:
        """A Zenoh callback that validates and runs a command. A handler that returns a
        Future (a command that takes time) is answered when it completes, from the
        thread that completes it: Zenoh's threads are never held up."""
        def reply(query: zenoh.Query, body: dict[str, Any] | None, error: str | None) -> None:
            try:
                if error is None:
                    query.reply(query.key_expr, encode(reply_message(name, body or {})),
                                encoding=zenoh.Encoding.APPLICATION_JSON)
                else:
                    query.reply_err(encode(error_message(name, error)),
                                    encoding=zenoh.Encoding.APPLICATION_JSON)
            except zenoh.ZError as err:         # the asker went away
                log.info("could not reply to %s: %s", name, err)
            finally:
                # Finalise the query now: a reply made after the callback has returned
                # is otherwise held until the query object is collected (measured: the
                # asker then waits for its whole timeout).
                query.drop()

        key = f"{self.prefix}/cmd/{name}"

        def answer(query: zenoh.Query) -> None:
            try:
                payload = self._command_payload(name, key, query)
            except CommandError as err:
                self.refused += 1
                reply(query, None, str(err))
                return
            self.commands += 1
            try:
                outcome = handler(payload)
            except CommandError as err:
                reply(query, None, str(err))
                return
            except Exception as err:      # a handler's bug must not take the daemon down
                log.exception("command %s failed", name)
                reply(query, None, f"internal error: {shorten(str(err))}")
                return
            if isinstance(outcome, Future):
                def done(future: Future) -> None:
                    err = future.exception()
                    reply(query, None if err else future.result(),
                          None if err is None else str(err))
                outcome.add_done_callback(done)
            else:
                reply(query, outcome, None)
        return answer

    @staticmethod
    def _command_payload(name: str, key: str, query: zenoh.Query) -> dict[str, Any]:
        """The payload of a query for exactly this command's ``key``, parsed. A wildcard
        (or ``$*``) query reaches every queryable it intersects, and would otherwise run
        each of them — several commands at once, or those of a head it was not meant for."""
        asked = str(query.key_expr)
        if asked != key:
            raise CommandError(f"{name}: the query is for {shorten(asked)!r}, not a command "
                               f"key; a command runs only on its exact key ({key}, no "
                               "wildcards)")
        if query.payload is None:
            return {}
        check_size(name, len(query.payload))     # before a copy is made
        return parse_payload(name, query.payload.to_bytes())

    def publish(self, topic: str, message: dict[str, Any]) -> None:
        """Queue a sample; never blocks (the oldest queued sample is dropped if full)."""
        item = (topic, encode(message))
        while True:
            try:
                self._queue.put_nowait(item)
                return
            except queue.Full:
                try:
                    self._queue.get_nowait()
                    self.dropped += 1
                except queue.Empty:
                    pass

    def _drain(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            topic, payload = item
            publisher = self._publishers.get(topic)
            if publisher is None:
                continue
            try:
                publisher.put(payload)
                self.sent += 1
            except zenoh.ZError as err:
                log.warning("publishing on %s failed: %s", topic, err)

    def close(self) -> None:
        """Undeclare everything and close the session. Safe twice."""
        if self._sender is not None:
            try:
                self._queue.put(None, timeout=1.0)   # after what is queued: flushed first
            except queue.Full:
                log.warning("bus sender stuck; %d samples not sent", self._queue.qsize())
            self._sender.join(timeout=2.0)
            self._sender = None
        session, self.session = self.session, None
        if session is None:
            return
        for entity in [self._token, *self._queryables, *self._publishers.values()]:
            if entity is not None:
                try:
                    entity.undeclare()
                except zenoh.ZError as err:
                    log.debug("undeclare: %s", err)
        self._token, self._queryables, self._publishers = None, [], {}
        session.close()


class Client:
    """A person's tool talking to a running daemon."""

    def __init__(self, head: str, connect: str, mode: str = "client", *, user: str = "",
                 password: str = "") -> None:
        self.head = head
        self.prefix = f"headd/{head}"
        self.endpoint = connect
        self.user = user
        settings = BusSettings(mode=mode, listen=(), connect=(connect,), user=user,
                               password=password)
        try:
            self.session = open_session(settings)
        except BusError as err:
            reason = str(err).split(": ", 1)[-1]
            raise BusError(f"cannot reach the daemon at {connect}: {reason}") from None

    def alive(self, timeout_s: float = 2.0) -> bool:
        replies = self.session.liveliness().get(f"{self.prefix}/alive", timeout=timeout_s)
        return any(r.ok is not None for r in replies)

    def call(self, command: str, payload: dict[str, Any] | None = None,
             timeout_s: float = 10.0) -> dict[str, Any]:
        """The daemon's reply to a command; raises CommandError for an error reply and
        BusError when nothing answers."""
        body = b"" if payload is None else encode(payload)
        for reply in self.session.get(f"{self.prefix}/cmd/{command}", payload=body,
                                      timeout=timeout_s):
            if reply.ok is not None:
                return json.loads(reply.ok.payload.to_bytes())
            message = json.loads(reply.err.payload.to_bytes())
            raise CommandError(message.get("error", "error"))
        # Zenoh drops a query its access control refuses: it looks like no answer at all.
        refused = (f" (or its access control does not let user {self.user!r} call commands)"
                   if self.user else "")
        raise BusError(f"no daemon {self.head!r} answered {command} at {self.endpoint} "
                       f"within {timeout_s:g} s{refused}")

    def subscribe(self, keyexpr: str, callback: Callable[[str, dict[str, Any]], None]) -> Any:
        def on_sample(sample: zenoh.Sample) -> None:
            try:
                message = json.loads(sample.payload.to_bytes())
            except ValueError:
                message = {"raw": sample.payload.to_bytes().decode("utf-8", "replace")}
            callback(str(sample.key_expr), message)
        return self.session.declare_subscriber(keyexpr, on_sample)

    def close(self) -> None:
        self.session.close()
