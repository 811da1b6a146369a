"""``headd jog``'s session with a running daemon, apart from its screen: the keys' steps
sent over the bus as moves, the state as it comes, and the loss of the daemon.

A step is a bounded relative move (``cmd/move``, relative, no wait). A key pressed while
the last step still runs is added to what is pending (none is lost), and one more step of
each pending axis is sent, as a move that takes over from the running one (the daemon
counts it from that one's targets), as soon as no axis's target leads where it was last
seen by more than one step. So no axis is ever sent more than two steps beyond where jog
last saw it: when
jog loses the daemon (its liveliness token goes, or no state comes for
``LOST_AFTER_PERIODS`` state periods), the head ends what is left of its step and holds;
nothing keeps it running without jog's keys. Jog then sends a stop all the same (it
reaches a daemon whose state is lost on the way back) and ends.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from headd.bus import BusError, Client
from headd.bus.client import undeclare_all
from headd.bus.messages import CommandError

STEPS_DEG = (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0)
LOST_AFTER_PERIODS = 5          # no state for this many state periods: the daemon is lost
LOST_AFTER_MIN_S = 1.0          # ... and never less than this (a loaded machine's hiccup)
CALL_TIMEOUT_S = 2.0            # a move or a stop: the daemon answers at once
HOME_TIMEOUT_S = 60.0           # a home is answered when the head is homed
PAN, TILT, VERGENCE = ("pan",), ("tilt",), ("left_vergence", "right_vergence")


def lost_after_s(state_rate_hz: float) -> float:
    """How long without a state means the daemon is lost, at its state rate."""
    return max(LOST_AFTER_MIN_S, LOST_AFTER_PERIODS / state_rate_hz)


class JogSession:
    """What ``headd jog`` knows and does, from the UI thread (the keys, :meth:`tick`) and
    Zenoh's (the state, the token). ``message`` is the last reply or refusal in words."""

    def __init__(self, client: Client, *, step_deg: float = 1.0, speed: float | None = None,
                 lost_after: float = LOST_AFTER_MIN_S, call_timeout_s: float = CALL_TIMEOUT_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.client = client
        self.call_timeout_s = call_timeout_s
        self.step_deg = min(STEPS_DEG, key=lambda s: abs(s - step_deg))
        self.speed = speed
        self.lost_after_s = lost_after
        self._clock = clock
        self._lock = threading.Lock()
        self._gone = threading.Event()
        self._subscriptions: list[Any] = []
        self.axes: list[str] = []
        self.limits: dict[str, tuple[float, float]] = {}
        self.state: dict[str, Any] = {}           # the last headd/state/1 (or status)
        self._state_at = clock()                  # when it came, on our clock
        self.pending: dict[str, float] = {}       # steps pressed, not yet sent
        self.targets: dict[str, float] = {}       # where the last move sent each axis
        self._sent_t = 0.0                        # the daemon's time of that move's reply
        self.homing = False
        self.message = "ready"
        self.lost: str | None = None

    # ---- the daemon --------------------------------------------------------------------
    def start(self) -> None:
        """Ask the daemon for its status (its axes and their limits), then follow its
        state and its liveliness token. Raises BusError when no daemon answers."""
        status = self.client.call("status", timeout_s=self.call_timeout_s)
        self.axes = list(status["axes"])
        self.limits = {n: (lo, hi) for n, (lo, hi) in status.get("limits_deg", {}).items()}
        self._take_state({"t": status["t"], "mode": status["mode"], "fault": status["fault"],
                          "axes": status["axes"]})
        prefix = self.client.prefix
        self._subscriptions = [
            self.client.subscribe(f"{prefix}/state", lambda _key, m: self._take_state(m)),
            self.client.when_gone(self._gone.set)]

    def _take_state(self, message: dict[str, Any]) -> None:
        if not isinstance(message.get("axes"), dict):
            return                                # not a state: nothing to show
        with self._lock:
            self.state = message
            self._state_at = self._clock()

    def check_lost(self) -> str | None:
        """Why the daemon is lost, or None; once lost, it stays lost."""
        if self.lost is None:
            silent = self._clock() - self._state_at
            if self._gone.is_set():
                self.lost = ("its liveliness token went (it stopped, or the link to it "
                             "was lost)")
            elif silent > self.lost_after_s:
                self.lost = (f"no state from it for {silent:.1f} s (more than "
                             f"{self.lost_after_s:g} s)")
        return self.lost

    def close(self) -> None:
        undeclare_all(self._subscriptions)

    # ---- the keys ----------------------------------------------------------------------
    def jog(self, axes: Sequence[str], sign: int) -> None:
        """One step of ``axes`` (each by ``sign`` × the step), sent now or as soon as the
        running step allows."""
        present = [a for a in axes if a in self.axes]
        if not present:
            self.message = f"this head has no {' or '.join(axes)} axis"
            return
        if self.homing:
            self.message = "homing: wait until it ends (space stops it)"
            return
        for name in present:
            self.pending[name] = self.pending.get(name, 0.0) + sign * self.step_deg
        self.tick()

    def change_step(self, finer: bool) -> None:
        i = STEPS_DEG.index(self.step_deg) + (-1 if finer else 1)
        self.step_deg = STEPS_DEG[min(max(i, 0), len(STEPS_DEG) - 1)]

    def tick(self) -> None:
        """Send what is pending once the running step allows it."""
        if self.pending and not self.homing and self._may_send():
            self._send_move()

    def _may_send(self) -> bool:
        """No move runs (a state newer than the last one sent says so), or every pending
        axis's target is within a step of where it was last seen."""
        with self._lock:
            state = self.state
        if state.get("t", 0.0) > self._sent_t and state.get("mode") != "moving":
            return True
        axes = state.get("axes", {})
        return all(abs(self.targets[n] - axes[n]["position_deg"]) <= self.step_deg + 1e-9
                   for n in self.pending if n in self.targets and n in axes)

    def _send_move(self) -> None:
        """At most one step of each pending axis (the rest stays pending), as a relative
        move that takes over from the running one. A refusal drops what is pending."""
        step = self.step_deg
        offsets = {n: math.copysign(min(abs(v), step), v) for n, v in self.pending.items()}
        self.pending = {n: v - offsets[n] for n, v in self.pending.items()
                        if abs(v - offsets[n]) > 1e-9}
        payload: dict[str, Any] = {"axes": offsets, "relative": True, "wait": False}
        if self.speed is not None:
            payload["speed"] = self.speed
        try:
            reply = self.client.call("move", payload, timeout_s=self.call_timeout_s)
        except CommandError as err:     # refused: what runs, runs on as it was
            self.message, self.pending = str(err), {}
            return
        except BusError as err:         # taken or not: what runs now is not known to jog
            self.message, self.pending, self.targets = str(err), {}, {}
            return
        sent = {n: float(v) for n, v in reply["targets_deg"].items()}
        self.targets.update(sent)
        self._sent_t = float(reply["t"])
        self.message = f"move (job {reply['job']}): " + ", ".join(
            f"{n} to {v:.3f}" for n, v in sent.items())

    def stop(self, timeout_s: float | None = None) -> str:
        """Stop the job and the axes, forgetting what is pending; the reply in words."""
        self.pending, self.targets = {}, {}
        try:
            reply = self.client.call("stop", timeout_s=timeout_s or self.call_timeout_s)
        except (CommandError, BusError) as err:
            self.message = str(err)
        else:
            self.message = f"stop: stopped (was {reply.get('was')})" + (
                f"; {reply['note']}" if reply.get("note") else "")
        return self.message

    def home(self) -> None:
        """Home the head, on a thread of its own (a home is answered when it is done, and
        the keys, the stop among them, must go on meanwhile)."""
        if self.homing:
            return
        self.pending, self.targets, self.homing = {}, {}, True
        self.message = "home: homing"

        def run() -> None:
            try:
                self.client.call("home", timeout_s=HOME_TIMEOUT_S)
                self.message = "home: homed"
            except (CommandError, BusError) as err:
                self.message = str(err)
            finally:
                self.homing = False
        threading.Thread(target=run, name="headd-jog-home", daemon=True).start()

    # ---- what the screen shows -------------------------------------------------------
    def snapshot(self) -> dict[str, Any]:
        """The last state, as one consistent copy."""
        with self._lock:
            return dict(self.state)
