"""A person's tool on the bus: commands to a running daemon, and its samples."""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import zenoh

from headd.bus.messages import CommandError, encode
from headd.bus.session import BusError, BusSettings, open_session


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
