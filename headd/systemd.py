"""systemd's notification protocol (sd_notify), on the socket module alone.

systemd passes ``NOTIFY_SOCKET`` (a path, or ``@name`` in the abstract namespace) and,
with ``WatchdogSec=``, ``WATCHDOG_USEC`` (and ``WATCHDOG_PID``). The service sends
newline-separated ``KEY=value`` assignments in one datagram each: ``READY=1``,
``STATUS=...``, ``WATCHDOG=1``, ``STOPPING=1``. Outside systemd there is no socket and
every call does nothing.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
from collections.abc import Mapping

log = logging.getLogger(__name__)


MAX_VALUE_CHARS = 300     # a STATUS line that systemctl shows whole


def clean_assignment(assignment: str) -> str:
    """``KEY=value`` as one short printable line. A value is one line of the message (a
    newline would start a bogus assignment), and a value that carries what a garbled line
    sent must neither fill the terminal of ``systemctl status`` nor make the datagram too
    long to send at all."""
    text = "".join(c if c.isprintable() else " " for c in assignment)
    key, _, value = text.partition("=")
    if len(value) > MAX_VALUE_CHARS:
        value = value[:MAX_VALUE_CHARS - 3] + "..."
    return f"{key}={value}"


class Notifier:
    """Sends notifications to the service manager, if there is one. Never raises: a
    manager that went away must not take the daemon with it."""

    def __init__(self, address: str | None = None, watchdog_usec: int | None = None) -> None:
        self.address = address or None
        self.watchdog_usec = watchdog_usec if watchdog_usec and watchdog_usec > 0 else None
        self.sent = 0
        self._socket: socket.socket | None = None
        self._lock = threading.Lock()       # the control and supervisor threads both send
        self._warned = False

    @classmethod
    def from_environment(cls, environ: Mapping[str, str] = os.environ) -> Notifier:
        """As systemd sets it up; the watchdog only when it is meant for this process."""
        usec: int | None = None
        raw = environ.get("WATCHDOG_USEC", "")
        pid = environ.get("WATCHDOG_PID", "")
        if raw:
            try:
                usec = int(raw)
            except ValueError:
                log.warning("WATCHDOG_USEC=%r is not a number of microseconds: no watchdog",
                            raw)
            if pid and pid != str(os.getpid()):
                usec = None          # the watchdog is for another process (our parent)
        return cls(environ.get("NOTIFY_SOCKET"), usec)

    @property
    def enabled(self) -> bool:
        return self.address is not None

    @property
    def watchdog_interval_s(self) -> float | None:
        """How often to send WATCHDOG=1: half the manager's timeout, as systemd advises,
        less a tenth of that half, so that a late wake-up never makes a gap longer than
        the half."""
        return None if self.watchdog_usec is None else 0.9 * self.watchdog_usec / 2e6

    def notify(self, *assignments: str) -> bool:
        """Send ``KEY=value`` assignments in one datagram; False if not sent."""
        if self.address is None:
            return False
        data = "\n".join(clean_assignment(a) for a in assignments).encode("utf-8", "replace")
        address = "\0" + self.address[1:] if self.address.startswith("@") else self.address
        try:
            with self._lock:
                if self._socket is None:
                    self._socket = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
                self._socket.sendto(data, address)
        except OSError as err:
            if not self._warned:            # once: a missing manager would flood the log
                log.warning("cannot notify the service manager at %s: %s", self.address, err)
                self._warned = True
            return False
        self._warned = False                # the next failure, after this success, is news
        self.sent += 1
        return True

    def ready(self, status: str) -> bool:
        return self.notify("READY=1", f"STATUS={status}")

    def status(self, status: str) -> bool:
        return self.notify(f"STATUS={status}")

    def watchdog(self) -> bool:
        return self.notify("WATCHDOG=1")

    def stopping(self, status: str = "stopping") -> bool:
        return self.notify("STOPPING=1", f"STATUS={status}")

    def close(self) -> None:
        """Safe twice."""
        with self._lock:
            sock, self._socket = self._socket, None
        if sock is not None:
            sock.close()
