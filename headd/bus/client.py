"""A person's tool on the bus: commands to a running daemon, and its samples."""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import zenoh
import zenoh.ext

from headd.bus.messages import LIVE, CommandError, encode, sender_attachment
from headd.bus.session import BusError, BusSettings, open_session


def attachment_json(sample: zenoh.Sample) -> dict[str, Any] | None:
    """A sample's attachment as a JSON object, or None (none, or not one)."""
    if sample.attachment is None:
        return None
    try:
        value = json.loads(sample.attachment.to_bytes())
    except ValueError:
        return None
    return value if isinstance(value, dict) else None


def undeclare_all(subscriptions: list[Any]) -> None:
    """Undeclare each of ``subscriptions`` (subscribers, liveliness subscribers), and empty
    the list; one of a session already closed has nothing to undeclare."""
    for subscription in subscriptions:
        try:
            subscription.undeclare()
        except Exception:           # a session already closed: nothing more comes
            pass
    subscriptions.clear()


class Client:
    """A person's tool talking to a running daemon."""

    def __init__(self, head: str, connect: str, mode: str = "client", *, user: str = "",
                 password: str = "", wait_s: float = 2.0) -> None:
        self.head = head
        self.prefix = f"headd/{head}"
        self.endpoint = connect
        self.user = user
        settings = BusSettings(mode=mode, listen=(), connect=(connect,), user=user,
                               password=password, connect_timeout_s=wait_s)
        try:
            self.session = open_session(settings)
        except BusError as err:
            reason = str(err).split(": ", 1)[-1]
            raise BusError(f"cannot reach the daemon at {connect}: {reason}") from None

    def alive(self, timeout_s: float = 2.0) -> bool:
        replies = self.session.liveliness().get(f"{self.prefix}/alive", timeout=timeout_s)
        return any(r.ok is not None for r in replies)

    def wait_alive(self, timeout_s: float) -> bool:
        """Whether the daemon is, or comes, alive within ``timeout_s``."""
        import time

        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if self.alive(timeout_s=max(0.1, min(1.0, left))):
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.05)

    def tokens(self, keyexpr: str, timeout_s: float = 2.0) -> list[str]:
        """The liveliness tokens alive under ``keyexpr`` (a ROS 2 graph's, say)."""
        replies = self.session.liveliness().get(keyexpr, timeout=timeout_s)
        return [str(r.ok.key_expr) for r in replies if r.ok is not None]

    def when_gone(self, callback: Callable[[], None]) -> Any:
        """Call ``callback`` when the daemon's liveliness token goes (it stopped, or the
        link to it is lost)."""
        def on_sample(sample: zenoh.Sample) -> None:
            if sample.kind == zenoh.SampleKind.DELETE:
                callback()
        return self.session.liveliness().declare_subscriber(f"{self.prefix}/alive", on_sample)

    def call(self, command: str, payload: dict[str, Any] | None = None,
             timeout_s: float = 10.0) -> dict[str, Any]:
        """The daemon's reply to a command; raises CommandError for an error reply and
        BusError when nothing answers."""
        body = b"" if payload is None else encode(payload)
        sender = sender_attachment(self.user, str(self.session.info.zid()))
        for reply in self.session.get(f"{self.prefix}/cmd/{command}", payload=body,
                                      attachment=sender, timeout=timeout_s):
            if reply.ok is not None:
                return json.loads(reply.ok.payload.to_bytes())
            try:
                message = json.loads(reply.err.payload.to_bytes())
            except ValueError:
                # Zenoh's own error reply, not the daemon's: its query timed out ("Timeout")
                # while a queryable it had routed it to was silent (a daemon that hangs).
                break
            raise CommandError(message.get("error", "error"))
        # Zenoh drops a query its access control refuses: it looks like no answer at all.
        refused = (f" (or its access control does not let user {self.user!r} call commands)"
                   if self.user else "")
        raise BusError(f"no daemon {self.head!r} answered {command} at {self.endpoint} "
                       f"within {timeout_s:g} s{refused}")

    def subscribe(self, keyexpr: str, callback: Callable[[str, dict[str, Any]], None]) -> Any:
        """Every sample on ``keyexpr`` as its key and its JSON; a sample that is not JSON
        (a camera's JPEG) as its encoding, its size and its attachment's JSON."""
        def on_sample(sample: zenoh.Sample) -> None:
            data = sample.payload.to_bytes()
            try:
                message = json.loads(data)
            except ValueError:
                if str(sample.encoding) == "image/jpeg":
                    message = {"encoding": "image/jpeg", "bytes": len(data),
                               "attachment": attachment_json(sample)}
                else:
                    message = {"raw": data.decode("utf-8", "replace")}
            callback(str(sample.key_expr), message)
        return self.session.declare_subscriber(keyexpr, on_sample)

    def subscribe_bytes(self, keyexpr: str, callback: Callable[[str, bytes], None],
                        history: int = 0) -> Any:
        """Every sample on ``keyexpr`` as its key and its payload's bytes. ``history``: also
        the last ``history`` samples of each publisher that keeps them (a ROS 2
        transient_local one: :func:`headd.bus.service.history_publisher`), one that comes
        later included, as rmw_zenoh's transient_local subscribers ask for them."""
        def on_sample(sample: zenoh.Sample) -> None:
            callback(str(sample.key_expr), sample.payload.to_bytes())
        if not history:
            return self.session.declare_subscriber(keyexpr, on_sample)
        return zenoh.ext.declare_advanced_subscriber(
            self.session, keyexpr, on_sample,
            history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=history),
            recovery=zenoh.ext.RecoveryConfig(periodic_queries=None, heartbeat=True))

    def subscribe_images(self, side: str, callback: Callable[[bytes, dict[str, Any]], None],
                         live: bool = False) -> Any:
        """Each JPEG of camera ``side`` (left, right) on ``headd/{head}/camera/<side>``
        (``live``: on ``@live/camera/<side>``, at the frame rate), with its metadata
        (docs/messages.md, headd/camera-image/1); a sample without metadata is dropped."""
        def on_sample(sample: zenoh.Sample) -> None:
            metadata = attachment_json(sample)
            if metadata is not None:
                callback(sample.payload.to_bytes(), metadata)
        key = f"{self.prefix}/{LIVE}/camera/{side}" if live else f"{self.prefix}/camera/{side}"
        return self.session.declare_subscriber(key, on_sample)

    def close(self) -> None:
        self.session.close()
