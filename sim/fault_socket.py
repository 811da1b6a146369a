"""The fault commands of :mod:`headd.sim.faults` on a Unix socket (``[sim] faults``): the
in-process simulator of ``headd run`` takes them from outside the daemon's process, as
``headd sim`` takes them on its standard input.

A client connects, writes one command a line and reads one JSON answer a line, the same
answers ``headd sim`` prints. Only the in-process simulator opens it (the config refuses
``sim.faults`` with any other motion backend), and the socket is its owner's alone (mode
0600 in a directory of the owner's choosing): a real head has no such socket.
"""

from __future__ import annotations

import json
import logging
import os
import socket
import stat
import threading

from headd.drivers.errors import NotConfiguredError
from headd.sim.faults import FaultServer, answer_fault_line

log = logging.getLogger(__name__)

LONGEST_LINE = 1024          # a command is a few words; a longer line is refused
LONGEST_PATH = 107           # sun_path's 108 bytes, its terminating NUL included


class FaultSocketError(NotConfiguredError):
    """The socket cannot be made where ``sim.faults`` says (a driver's error: ``headd
    run`` stops with its one line, as for a port it cannot open)."""


class FaultSocket:
    """Serve ``server``'s fault commands on a Unix stream socket at ``path`` until
    :meth:`stop`; a connection at a time, each answered line by line."""

    def __init__(self, path: str, server: FaultServer) -> None:
        self.path = path
        self.server = server
        self._listener: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stopping = threading.Event()

    @property
    def serving(self) -> bool:
        return self._listener is not None

    def start(self) -> None:
        """Make the socket (an old one that nobody serves is replaced); raises
        FaultSocketError naming the path and why not."""
        if len(os.fsencode(self.path)) > LONGEST_PATH:
            raise FaultSocketError(f"sim.faults {self.path!r}: a Unix socket's path is at "
                                   f"most {LONGEST_PATH} bytes")
        self._remove_stale()
        listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        old_mask = os.umask(0o177)             # born 0600: nobody else may fault the head
        try:
            listener.bind(self.path)
        except OSError as err:
            listener.close()
            raise FaultSocketError(f"sim.faults {self.path!r}: {err.strerror}") from None
        finally:
            os.umask(old_mask)
        listener.listen(1)
        listener.settimeout(0.2)               # to see stop() between connections
        self._listener = listener
        self._stopping.clear()
        self._thread = threading.Thread(target=self._serve, name="sim-fault-socket",
                                        daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop serving and remove the socket; safe twice."""
        self._stopping.set()
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join(timeout=2.0)
        listener, self._listener = self._listener, None
        if listener is not None:
            listener.close()
            try:
                os.unlink(self.path)
            except FileNotFoundError:
                pass

    def _remove_stale(self) -> None:
        """A socket left by a daemon that was killed goes; anything else at the path, or
        a socket someone serves, is an error."""
        try:
            mode = os.lstat(self.path).st_mode
        except FileNotFoundError:
            return
        if not stat.S_ISSOCK(mode):
            raise FaultSocketError(f"sim.faults {self.path!r} exists and is not a socket")
        probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            probe.connect(self.path)
        except OSError:
            os.unlink(self.path)               # nobody listens: left by a killed daemon
            return
        finally:
            probe.close()
        raise FaultSocketError(f"sim.faults {self.path!r} is in use by another simulator")

    def _serve(self) -> None:
        listener = self._listener
        assert listener is not None
        while not self._stopping.is_set():
            try:
                conn, _ = listener.accept()
            except TimeoutError:
                continue
            except OSError:                    # closed under us
                return
            with conn:
                self._answer(conn)

    def _answer(self, conn: socket.socket) -> None:
        """One answer a line until the client closes (or goes quiet past stop())."""
        conn.settimeout(0.2)
        buffer = b""
        while not self._stopping.is_set():
            try:
                data = conn.recv(4096)
            except TimeoutError:
                continue
            except OSError:
                return
            if not data:
                return
            buffer += data
            *lines, buffer = buffer.split(b"\n")
            if len(buffer) > LONGEST_LINE:
                lines, buffer = [buffer], b""
            for raw in lines:
                answer = self._answer_line(raw)
                if answer is not None:
                    try:
                        conn.sendall(json.dumps(answer).encode() + b"\n")
                    except OSError:
                        return

    def _answer_line(self, raw: bytes) -> dict | None:
        if len(raw) > LONGEST_LINE:
            return {"ok": False, "error": f"a fault command is one short line; this one "
                                          f"is over {LONGEST_LINE} bytes"}
        line = raw.decode("utf-8", "replace")
        answer = answer_fault_line(self.server, line)
        if answer is not None and answer["ok"] and answer["fault"] != "status":
            # Said in the journal beside the fault the daemon then finds: it was asked for.
            log.warning("simulator: fault command %r on %s", answer["fault"], self.path)
        return answer
