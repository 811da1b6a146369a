"""The daemon's side of the bus: its publishers, its command queryables, its liveliness
token, under ``headd/{head}/...`` (docs/messages.md).

Publishing never blocks the caller: a sample goes into a bounded queue that a thread of
its own drains into Zenoh (when the queue is full the oldest sample goes, and is
counted). A command arrives on a Zenoh thread; its handler returns the reply body or
raises :class:`CommandError`, which becomes an error reply.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import zenoh
import zenoh.ext

from headd.bus.dispatch import Dispatcher, Queued
from headd.bus.messages import (
    LIVE,
    CommandError,
    check_size,
    encode,
    error_message,
    parse_payload,
    reply_message,
    sender_of,
    shorten,
)
from headd.bus.session import BusSettings, open_session

log = logging.getLogger(__name__)

Handler = Callable[[dict[str, Any]], dict[str, Any]]
Respond = Callable[[dict[str, Any] | None, str | None], None]     # (reply body, error)
LOSSLESS_QUEUE = 64        # whole frames (0.25 MB a camera): 1.3 s of a pair at 25 Hz
CAMERA_TOPICS = ("camera/left", "camera/right")
# Each camera at its frame rate, made only while someone subscribes to it by name.
LIVE_CAMERA_TOPICS = (f"{LIVE}/camera/left", f"{LIVE}/camera/right")
AT_ONCE = ("stop", "status", "map")     # commands run on Zenoh's thread as they come


# rmw_zenoh's heartbeat of a reliable transient_local publisher (rmw_publisher_data.cpp,
# SAMPLE_MISS_DETECTION_HEARTBEAT_PERIOD): a subscriber that missed its last sample asks
# for it again.
HEARTBEAT_S = 0.5

Publisher = zenoh.Publisher | zenoh.ext.AdvancedPublisher
Item = tuple[Publisher, bytes, bytes | None]


def history_publisher(session: zenoh.Session, key: str, history: int, reliable: bool,
                      options: dict[str, Any]) -> zenoh.ext.AdvancedPublisher:
    """A publisher that keeps its last ``history`` samples for subscribers that come
    later, as rmw_zenoh declares a transient_local one: zenoh-ext's advanced publisher,
    with a cache of that depth that answers their queries, detectable by its liveliness
    token (a subscriber that detects late publishers asks it for its history), its
    samples numbered and, if reliable, a sporadic heartbeat of the last number. (Numbered
    best effort too, where rmw_zenoh time-stamps them: a cache without numbers needs the
    session's timestamping, which a peer has not by default.)"""
    miss = zenoh.ext.MissDetectionConfig(heartbeat=None,
                                         sporadic_heartbeat=HEARTBEAT_S if reliable else None)
    return zenoh.ext.declare_advanced_publisher(
        session, key, cache=zenoh.ext.CacheConfig(history), publisher_detection=True,
        sample_miss_detection=miss, **options)


def done(body: dict[str, Any] | None) -> str:
    """A command's success as the journal says it: with the point a fixate measured."""
    point = (body or {}).get("point")
    if isinstance(point, dict) and point.get("z_mm") is not None:
        return (f"done: {point['z_mm']:.0f} mm at {point.get('azimuth_deg', 0.0):.1f}/"
                f"{point.get('elevation_deg', 0.0):.1f} deg")
    return "done"


def journaled(name: str, payload: dict[str, Any], respond: Respond, sender: str,
              level: int = logging.INFO) -> Respond:
    """``respond``, which then logs the command's outcome at ``level``: one line a command,
    with who sent it, what it asked and how long it took to answer; ``status`` (which
    pages and tools ask for all the time) only with -v. The answer first: a journal that
    is slow to take its line holds up no reply (a stop's least of all)."""
    t0 = time.monotonic()

    def logged(body: dict[str, Any] | None, error: str | None) -> None:
        took = time.monotonic() - t0
        try:
            respond(body, error)
        finally:
            outcome = done(body) if error is None else error.removeprefix(f"{name}: ")
            asked = f" {shorten(json.dumps(payload, separators=(',', ':')))}" if payload else ""
            log.log(logging.DEBUG if name == "status" else level, "%s%s from %s: %s "
                    "(%.2f s)", name, asked, sender, outcome, took)
    return logged


class _Sender:
    """A bounded queue and the thread that drains it into Zenoh: a full queue drops its
    oldest sample (counted), so that whoever publishes never waits."""

    def __init__(self, name: str, size: int) -> None:
        self._queue: queue.Queue[Item | None] = queue.Queue(size)
        self._closing = False
        self.dropped = 0
        self.sent = 0
        self._thread = threading.Thread(target=self._drain, name=name, daemon=True)
        self._thread.start()

    def put(self, item: Item) -> None:
        while not self._closing:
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
        while (item := self._queue.get()) is not None:
            publisher, payload, attachment = item
            try:
                publisher.put(payload, attachment=attachment)
                self.sent += 1
            except zenoh.ZError as err:
                log.warning("publishing on %s failed: %s", publisher.key_expr, err)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def close(self, timeout_s: float) -> None:
        """What is queued sent first (within ``timeout_s``), then the thread ended; safe
        twice (its counts stay)."""
        if not self._thread.is_alive():
            return
        self._closing = True             # no sample from now on takes the sentinel's place
        try:
            self._queue.put(None, timeout=timeout_s)
        except queue.Full:
            log.warning("bus sender stuck; %d samples not sent", self._queue.qsize())
        self._thread.join(timeout=2.0)


@dataclass
class Bus:
    """The daemon's side: ``headd/{head}/...``."""

    head: str
    settings: BusSettings = field(default_factory=BusSettings)

    def __post_init__(self) -> None:
        self.prefix = f"headd/{self.head}"
        self.session: zenoh.Session | None = None
        self._publishers: dict[str, Publisher] = {}
        self._queryables: list[zenoh.Queryable] = []
        self._subscribers: list[zenoh.Subscriber] = []
        self._entries: dict[str, Callable[[dict[str, Any], Respond], None]] = {}
        self._tokens: list[zenoh.LivelinessToken] = []
        self._lossless: set[str] = set()
        self._senders: dict[str, _Sender] = {}     # "samples"; "whole frames", lossless
        # A Zenoh entity used by one thread (a publisher's matching status, asked by the
        # image thread) while another undeclares it raises "Already borrowed" in both;
        # at exit it aborted the process. Asking and undeclaring take turns.
        self._entities = threading.Lock()
        self.dispatcher = Dispatcher()
        self.commands = 0        # queries that reached a handler
        self.refused = 0         # queries refused before one: not a command key, bad payload

    def open(self) -> None:
        self.session = open_session(self.settings, self.prefix)
        for topic in ("state", "vergence", "depth/point", "depth/map"):
            self.declare(topic, f"{self.prefix}/{topic}", zenoh.Encoding.APPLICATION_JSON)
        for topic in CAMERA_TOPICS + LIVE_CAMERA_TOPICS:   # a JPEG, its metadata attached
            self.declare(topic, f"{self.prefix}/{topic}", zenoh.Encoding.IMAGE_JPEG)
        self._senders["samples"] = _Sender("headd-bus", self.settings.queue_size)
        self.declare_token(f"{self.prefix}/alive")

    def declare(self, name: str, key: str, encoding: zenoh.Encoding | None = None, *,
                lossless: bool = False, reliable: bool = True, history: int = 0) -> None:
        """A publisher on ``key``, published to as ``name`` (the daemon's own topics are
        named by their key under the prefix; others, such as ROS 2's, anywhere the
        access control lets the daemon publish). ``lossless``: a slow subscriber holds
        the sending back rather than lose a sample (Zenoh's default drops it), so that a
        recording has every one: on a sender and queue of its own, so that what holds it
        back holds back nothing else; its queue (``LOSSLESS_QUEUE``) still drops its
        oldest, counted, when the subscriber cannot keep up at all. ``reliable``: Zenoh's
        reliability (best effort where a lost sample is soon replaced, as images).
        ``history``: the last ``history`` samples are kept for subscribers that come
        later and ask for them (:func:`history_publisher`)."""
        assert self.session is not None
        congestion = zenoh.CongestionControl.BLOCK if lossless else zenoh.CongestionControl.DROP
        options: dict[str, Any] = dict(
            encoding=encoding or zenoh.Encoding.ZENOH_BYTES, congestion_control=congestion,
            reliability=zenoh.Reliability.RELIABLE if reliable else
            zenoh.Reliability.BEST_EFFORT)
        self._publishers[name] = (
            history_publisher(self.session, key, history, reliable, options) if history
            else self.session.declare_publisher(key, **options))
        if lossless:
            self._lossless.add(name)
            if "whole frames" not in self._senders:
                self._senders["whole frames"] = _Sender("headd-bus-frames", LOSSLESS_QUEUE)

    def matching(self, name: str) -> bool:
        """Whether anyone subscribes to what publisher ``name`` puts (what costs to make,
        such as full-rate images, is then made only for someone)."""
        with self._entities:
            publisher = self._publishers.get(name)           # none once closed
            if isinstance(publisher, zenoh.ext.AdvancedPublisher):
                return True           # it keeps its samples for those who come later
            try:
                return publisher is not None and publisher.matching_status.matching
            except zenoh.ZError:
                return False

    def declare_token(self, key: str) -> None:
        """A liveliness token, undeclared when the bus closes."""
        assert self.session is not None
        self._tokens.append(self.session.liveliness().declare_token(key))

    @property
    def zid(self) -> str:
        """The session's Zenoh id."""
        assert self.session is not None
        return str(self.session.info.zid())

    def serve(self, handlers: dict[str, Handler], at_once: tuple[str, ...] = AT_ONCE) -> None:
        """Declare ``cmd/<name>`` for each handler. Those named in ``at_once`` run on
        Zenoh's thread as they come (a ``stop`` refuses what is queued first); the others
        in turn on the dispatcher's (:mod:`headd.bus.dispatch`). Other surfaces (ROS 2's
        services and topics) put their commands through the same way: :meth:`take`."""
        assert self.session is not None
        for name, handler in handlers.items():
            self._entries[name] = self._entry(name, handler, name in at_once or name == "stop")
            self._queryables.append(self.session.declare_queryable(
                f"{self.prefix}/cmd/{name}", self._answerer(name)))

    def take(self, name: str, payload: dict[str, Any], respond: Respond, *,
             sender: str = "anonymous", level: int = logging.INFO) -> None:
        """Run (or queue) the command ``name`` with its parsed ``payload``, as the command
        queryables do, from any surface; ``respond(body, error)`` answers it once (exactly
        one of the two given), from whichever thread finishes it. A command refused before
        its handler (too many in flight, after a stop) is answered at once, and counted.
        Its outcome is logged with ``sender``, who sent it, at ``level``
        (:func:`journaled`)."""
        respond = journaled(name, payload, respond, sender, level)
        try:
            self._entries[name](payload, respond)
        except CommandError as err:
            self.refused += 1
            respond(None, str(err))

    def refuse(self, respond: Respond, error: str) -> None:
        """Answer a command refused before it could be taken (a bad payload), counted."""
        self.refused += 1
        respond(None, error)

    def _entry(self, name: str, handler: Handler,
               at_once: bool) -> Callable[[dict[str, Any], Respond], None]:
        """Run a command's handler, or queue it. A handler that returns a Future (a
        command that takes time) is answered when it completes, from the thread that
        completes it: Zenoh's threads are never held up. Raises :class:`CommandError` if
        the dispatcher refuses it."""
        dispatcher = self.dispatcher

        def reply(respond: Respond, body: dict[str, Any] | None, error: str | None) -> None:
            """The answer to a command that reached its turn (counted out of those in
            flight)."""
            try:
                respond(body, error)
            finally:
                if not at_once:
                    dispatcher.release(name)

        def run(respond: Respond, payload: dict[str, Any]) -> Any:
            """Run the handler and answer with its outcome, which is returned (None if it
            raised)."""
            try:
                outcome = handler(payload)
            except CommandError as err:
                reply(respond, None, str(err))
                return None
            except Exception as err:      # a handler's bug must not take the daemon down
                log.exception("command %s failed", name)
                reply(respond, None, f"internal error: {shorten(str(err))}")
                return None
            if isinstance(outcome, Future):
                def done(future: Future) -> None:
                    err = future.exception()
                    reply(respond, None if err else future.result(),
                          None if err is None else str(err))
                outcome.add_done_callback(done)
            else:
                reply(respond, outcome, None)
            return outcome

        def enter(payload: dict[str, Any], respond: Respond) -> None:
            if not at_once:                 # admitted and queued, or refused (raises)
                dispatcher.put(Queued(name, partial(run, respond, payload),
                                      partial(reply, respond, None)))
            self.commands += 1
            if name == "stop":
                with dispatcher.stopping() as stop:
                    outcome = run(respond, payload)
                    if isinstance(outcome, dict) and outcome.get("stopped") is False:
                        stop.keep()      # a stop of a job not the daemon's: nothing stopped
            elif at_once:
                run(respond, payload)
        return enter

    def _answerer(self, name: str) -> Callable[[zenoh.Query], None]:
        """A Zenoh callback that validates a command's query and takes it (:meth:`take`),
        answered in JSON."""
        key = f"{self.prefix}/cmd/{name}"

        def send(query: zenoh.Query, body: dict[str, Any] | None, error: str | None) -> None:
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

        def answer(query: zenoh.Query) -> None:
            respond = partial(send, query)
            attachment = query.attachment
            sender = sender_of(None if attachment is None else attachment.to_bytes())
            try:
                payload = self._command_payload(name, key, query)
            except CommandError as err:
                self.refuse(journaled(name, {}, respond, sender), str(err))
                return
            self.take(name, payload, respond, sender=sender)
        return answer

    def declare_queryable(self, key: str, callback: Callable[[zenoh.Query], None]) -> None:
        """A queryable of another surface's (ROS 2's services: complete, as rmw_zenoh
        declares them), undeclared when the bus closes."""
        assert self.session is not None
        self._queryables.append(self.session.declare_queryable(key, callback, complete=True))

    def declare_subscriber(self, key: str, callback: Callable[[zenoh.Sample], None]) -> None:
        """A subscriber (ROS 2's command topics), undeclared when the bus closes."""
        assert self.session is not None
        self._subscribers.append(self.session.declare_subscriber(key, callback))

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
        """Queue a JSON sample; never blocks (the oldest queued sample is dropped if full)."""
        self.publish_bytes(topic, encode(message))

    def publish_bytes(self, name: str, payload: bytes, attachment: bytes | None = None) -> None:
        """Queue a sample for the publisher ``name``, as :meth:`publish` does."""
        publisher = self._publishers.get(name)
        sender = self._senders.get("whole frames" if name in self._lossless else "samples")
        if publisher is not None and sender is not None:
            sender.put((publisher, payload, attachment))

    @property
    def sent(self) -> int:
        return sum(s.sent for s in self._senders.values())

    @property
    def dropped(self) -> int:
        return sum(s.dropped for s in self._senders.values())

    def close(self) -> None:
        """Undeclare everything and close the session. Safe twice."""
        if self.dropped:
            log.warning("the bus dropped %d samples (its queue of %d was full: a slow "
                        "subscriber, or a link that could not keep up)", self.dropped,
                        self.settings.queue_size)
        for sender in self._senders.values():
            sender.close(timeout_s=1.0)          # after what is queued: flushed first
        self.dispatcher.close()
        session, self.session = self.session, None
        if session is None:
            return
        # A sender still stuck in a put keeps its publisher borrowed: the session's close
        # undeclares those.
        stuck = any(sender.alive for sender in self._senders.values())
        publishers = [] if stuck else list(self._publishers.values())
        with self._entities:
            for entity in [*self._tokens, *self._queryables, *self._subscribers, *publishers]:
                try:
                    entity.undeclare()
                except zenoh.ZError as err:
                    log.debug("undeclare: %s", err)
            self._tokens, self._queryables, self._publishers = [], [], {}
            self._subscribers = []
        session.close()
