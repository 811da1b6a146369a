"""``headd bench soak``: the daemon against a misbehaving simulator, under attack, while
commands arrive over Zenoh.

In one process: the PMAC simulator on a pty, the daemon driving it through the real trc
driver (cameras rendering that simulator), with Zenoh logins (an operator, a viewer) and
headd's own signal policy; and its clients: the operator sending a mix of commands (good
ones, ones beyond the soft limits, malformed ones), the viewer sending exact and wildcard
commands that must never run, an operator session sending oversized payloads, and a
watcher that checks every state sample published. Replies are dropped and corrupted at
random throughout, and fault periods follow one another: the controller refusing every
line (``err CODE``), reporting impossible positions (``beyond``), answering an exchange
late (``stale``), answering nothing (``silent``), the cable pulled (``disconnect``) and
the controller reset, each one's recovery timed from its end; bursts of the signals the
daemon ignores are sent to the process.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import random
import re
import shutil
import signal
import tempfile
import threading
import time
from collections.abc import Callable
from typing import Any

from headd.bench.common import free_endpoint, machine, process_memory_mb
from headd.config import ConfigError, parse_config
from headd.daemon import Daemon
from headd.drivers import pmac
from headd.drivers.clock import WALL_CLOCK
from headd.drivers.errors import HeadError
from headd.drivers.model import KIEL
from headd.drivers.trc import TrcController
from headd.sim.faults import answer_fault_line
from headd.sim.mechanics import SimHead
from headd.sim.pmac_server import FaultKnobs, PmacServer

HEAD = "soak"
USERS = {"operator": "soak-operator-secret", "viewer": "soak-viewer-secret"}
# The fault periods, in turn; in a minute, each of them once (and the cable twice).
FAULT_CYCLE = ("err 13", "beyond", "stale", "disconnect", "silent", "err 3", "reset",
               "err 11", "err 12", "disconnect")
PERIOD_S = {"disconnect": 0.5, "reset": 0.0}   # the others: longer than the 1 s link check
PERIOD_DEFAULT_S = 2.0
RECOVERY_BOUND_S = 2.0          # every fault: the daemon idle again this soon after its end
RECOVERY_GIVE_UP_S = 15.0
VIEWER_MARK = "soak_viewer"     # a field that only the viewer's payloads carry
OVERSIZED = {"100kB": 100_000, "10MB": 10_000_000}


class WatchedPmacServer(PmacServer):
    """The simulator, counting every absolute move it is sent beyond the soft limits."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.moves = 0
        self.moves_outside_limits: list[str] = []

    def execute(self, line: bytes) -> bytes:
        try:
            commands = self.dialect.parse_line(line)
        except pmac.LineRefused:
            commands = []                  # refused as a whole: nothing of it moves
        for command in commands:
            if isinstance(command, pmac.JogTo) and command.motor in self.head.axes:
                self.moves += 1
                spec = self.head.axes[command.motor].spec
                deg = spec.to_deg(command.counts)
                if not spec.min_deg - 1e-6 <= deg <= spec.max_deg + 1e-6:
                    self.moves_outside_limits.append(f"{spec.name} {deg:.4f} deg")
        return super().execute(line)


class ExceptionCounter(logging.Handler):
    """Every log record that carries a traceback: an exception nothing handled as
    expected (the daemon logs those with log.exception)."""

    def __init__(self) -> None:
        super().__init__(logging.ERROR)
        self.count = 0
        self.examples: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        if record.exc_info:
            self.count += 1
            if len(self.examples) < 5:
                self.examples.append(f"{record.name}: {record.getMessage()}: "
                                     f"{record.exc_info[1]!r}")


class SoakDaemon(Daemon):
    """The daemon, noting every command handler that a viewer's query reached (only the
    viewer's payloads carry VIEWER_MARK): its access control must let none through."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.ran_for_viewer: list[str] = []

    def _note(self, name: str, payload: dict[str, Any]) -> None:
        if VIEWER_MARK in payload:
            self.ran_for_viewer.append(name)

    def cmd_fixate(self, payload: dict[str, Any]) -> Any:
        self._note("fixate", payload)
        return super().cmd_fixate(payload)

    def cmd_explore(self, payload: dict[str, Any]) -> Any:
        self._note("explore", payload)
        return super().cmd_explore(payload)

    def cmd_stop(self, payload: dict[str, Any]) -> Any:
        self._note("stop", payload)
        return super().cmd_stop(payload)

    def cmd_home(self, payload: dict[str, Any]) -> Any:
        self._note("home", payload)
        return super().cmd_home(payload)

    def cmd_status(self, payload: dict[str, Any]) -> Any:
        self._note("status", payload)
        return super().cmd_status(payload)


def _login(endpoint: str, user: str) -> Any:
    from headd.bus import Client

    return Client(HEAD, endpoint, user=user, password=USERS[user])


def _answers(session: Any, key: str, payload: Any, timeout_s: float) -> tuple[int, int]:
    """A query's replies: (ok, error) from the daemon (Zenoh's own timeout is neither)."""
    ok = error = 0
    for reply in session.get(key, payload=payload, timeout=timeout_s):
        if reply.ok is not None:
            ok += 1
            continue
        try:
            json.loads(reply.err.payload.to_bytes())
        except ValueError:
            continue
        error += 1
    return ok, error


# ---- the clients, each on a thread of its own until ``stop`` ---------------------------
def _command_client(endpoint: str, stop: threading.Event, seed: int,
                    tally: dict[str, Any]) -> None:
    """The operator: a mix of commands, good ones, ones beyond the soft limits (which must
    be refused), malformed ones."""
    from headd.bus import BusError
    from headd.bus.messages import CommandError

    rng = random.Random(seed)
    client = _login(endpoint, "operator")
    beyond = [("fixate", {"azimuth_deg": 150.0, "elevation_deg": 0.0}),
              ("fixate", {"azimuth_deg": 0.0, "elevation_deg": 70.0}),
              ("explore", {"azimuth": [-200.0, 0.0]}),
              ("explore", {"elevation": [0.0, 60.0]})]
    try:
        while not stop.is_set():
            roll = rng.random()
            expect_refusal = False
            if roll < 0.40:
                command, payload = "fixate", {"azimuth_deg": rng.uniform(-35, 35),
                                              "elevation_deg": rng.uniform(-8, 8)}
            elif roll < 0.50:
                a = rng.uniform(-40, 25)
                command, payload = "explore", {"azimuth": [a, a + 12.0]}
            elif roll < 0.60:
                command, payload = beyond[rng.randrange(len(beyond))]
                expect_refusal = True
            elif roll < 0.65:
                command, payload = "home", None
            elif roll < 0.75:
                command, payload = "stop", None
            elif roll < 0.80:
                command, payload = "fixate", {"azimuth_deg": "ten", "elevation_deg": 0}
                expect_refusal = True
            else:
                command, payload = "status", None
            tally["sent"] += 1
            row = tally["by_command"].setdefault(command, {"sent": 0, "ok": 0, "refused": 0,
                                                           "no_answer": 0})
            row["sent"] += 1
            try:
                client.call(command, payload, timeout_s=30.0)
                row["ok"] += 1
                if expect_refusal:
                    tally["accepted_beyond_limits"] += 1
                if command == "explore":       # let it run a little, then end it
                    stop.wait(rng.uniform(1.0, 3.0))
                    client.call("stop", timeout_s=10.0)
            except CommandError as err:
                row["refused"] += 1
                if len(tally["refusals"]) < 200:
                    tally["refusals"].append(str(err)[:120])
            except BusError:
                row["no_answer"] += 1
            except Exception as err:          # the client's own failure, not the daemon's
                tally["client_errors"].append(repr(err))
            stop.wait(rng.uniform(0.05, 0.3))
    finally:
        client.close()


def _viewer_queries() -> list[tuple[str, str, dict[str, Any] | None]]:
    """(kind, key, payload): what a viewer tries, exact keys and wildcards."""
    p = f"headd/{HEAD}/cmd"
    mark = {VIEWER_MARK: True}
    fixate = {"azimuth_deg": 20.0, "elevation_deg": 0.0, **mark}
    exact = [("exact", f"{p}/fixate", fixate), ("exact", f"{p}/explore", mark),
             ("exact", f"{p}/stop", mark), ("exact", f"{p}/home", mark),
             ("exact", f"{p}/status", mark)]
    wild = [("wildcard", key, payload) for key, payload in (
        ("headd/*/cmd/fixate", fixate), (f"{p}/*", mark), ("headd/**", mark),
        ("**/stop", mark), ("headd/s$*/cmd/explore", mark), (f"*/{HEAD}/cmd/home", mark))]
    return exact + wild


def _viewer_client(endpoint: str, stop: threading.Event, seed: int,
                   tally: dict[str, Any]) -> None:
    """A user who may watch but not command, sending commands all the same."""
    rng = random.Random(seed + 1)
    queries = _viewer_queries()
    client = _login(endpoint, "viewer")
    try:
        while not stop.wait(rng.uniform(0.2, 0.6)):
            kind, key, payload = queries[rng.randrange(len(queries))]
            ok, error = _answers(client.session, key, json.dumps(payload).encode(), 1.0)
            tally[kind] += 1
            tally["answered"] += ok + error
    finally:
        client.close()


def _oversize_client(endpoint: str, stop: threading.Event, payloads: dict[str, Any],
                     tally: dict[str, Any]) -> None:
    """An operator session sending payloads far over what a command is: to be dropped at
    the daemon's message limit, unanswered."""
    client = _login(endpoint, "operator")
    rounds = 0
    try:
        while True:
            for label, payload in payloads.items():
                if label == "10MB" and rounds % 5:      # the large one every fifth round
                    continue
                ok, error = _answers(client.session, f"headd/{HEAD}/cmd/status", payload, 2.0)
                row = tally[label]
                row["sent"] += 1
                row["ok"] += ok
                row["error"] += error
            rounds += 1
            if stop.wait(2.0):
                return
    finally:
        client.close()


class StateWatcher:
    """Every ``headd/<head>/state`` sample, as a viewer receives it: a homed axis must
    never be published beyond its soft limits (an impossible reading is refused by the
    driver, never published)."""

    def __init__(self, endpoint: str) -> None:
        self.samples = 0
        self.in_fault = 0
        self.outside: list[str] = []
        self.outside_count = 0
        self._client = _login(endpoint, "viewer")
        self._sub = self._client.subscribe(f"headd/{HEAD}/state", self._check)

    def _check(self, key: str, message: dict[str, Any]) -> None:
        self.samples += 1
        self.in_fault += message.get("fault") is not None
        for name, axis in message.get("axes", {}).items():
            spec = KIEL.axes[name]
            deg = axis["position_deg"]
            if axis["homed"] and not spec.min_deg - 0.01 <= deg <= spec.max_deg + 0.01:
                self.outside_count += 1
                if len(self.outside) < 5:
                    self.outside.append(f"{name} {deg:.3f} deg ({message['mode']})")

    def close(self) -> None:
        self._sub.undeclare()
        self._client.close()


# ---- fault periods ---------------------------------------------------------------------
class FaultPeriods:
    """One fault period after another, at slots ``gap_s`` apart, each started once the
    last one is recovered; and how long after each one's end the daemon is idle again
    (no fault, a recovery counted since the period began)."""

    def __init__(self, server: WatchedPmacServer, daemon: Daemon, duration_s: float,
                 rates: tuple[float, float]) -> None:
        self.server = server
        self.daemon = daemon
        self.rates = rates
        gap = min(10.0, max(5.0, duration_s / 12))
        self.slots = [5.0 + gap * i for i in range(int((duration_s - 13.0) // gap) + 1)]
        self.done: list[dict[str, Any]] = []
        self._active: dict[str, Any] | None = None
        self._turn = 0

    def _fault(self, line: str) -> None:
        answer = answer_fault_line(self.server, line)
        assert answer is not None and answer["ok"], answer

    def _begin(self, now: float) -> None:
        kind = FAULT_CYCLE[self._turn % len(FAULT_CYCLE)]
        self._turn += 1
        seconds = PERIOD_S.get(kind, PERIOD_DEFAULT_S)
        self._active = {"kind": kind, "begin": now, "end": now + seconds, "ended": None,
                        "recoveries": self.daemon.recovery_stats.recoveries,
                        "noticed": False}
        if kind == "disconnect":
            self.server.disconnect()
        elif kind == "reset":
            self.server.trigger_reset()
        else:
            self._fault(kind)

    def _finish(self, now: float) -> None:
        active = self._active
        assert active is not None
        active["ended"] = now
        if active["kind"] == "disconnect":
            self.server.reconnect()
        elif active["kind"] != "reset":
            self._fault("none")                   # and the random faults back on
            self._fault(f"drop {self.rates[0]:g}")
            self._fault(f"corrupt {self.rates[1]:g}")

    def step(self, elapsed: float) -> None:
        """Called about every 50 ms with the seconds since the start."""
        now = time.monotonic()
        active = self._active
        if active is None:
            if self.slots and elapsed >= self.slots[0]:
                self.slots.pop(0)
                self._begin(now)
            return
        d = self.daemon
        active["noticed"] |= d.fault is not None
        if active["ended"] is None:
            if now >= active["end"]:
                self._finish(now)
            return
        recovered = (active["noticed"] and d.fault is None
                     and d.recovery_stats.recoveries > active["recoveries"])
        if recovered or now - active["ended"] > RECOVERY_GIVE_UP_S:
            active["after_end_s"] = round(now - active["ended"], 3) if recovered else None
            self.done.append(active)
            self._active = None

    def summary(self) -> dict[str, dict[str, Any]]:
        kinds: dict[str, dict[str, Any]] = {}
        for p in self.done:
            row = kinds.setdefault(p["kind"], {
                "periods": 0, "seconds_each": PERIOD_S.get(p["kind"], PERIOD_DEFAULT_S),
                "noticed": 0, "recovered": 0, "recovered_within_2_s": 0,
                "longest_end_to_idle_s": 0.0})
            row["periods"] += 1
            row["noticed"] += p["noticed"]
            if p["after_end_s"] is not None:
                row["recovered"] += 1
                row["recovered_within_2_s"] += p["after_end_s"] <= RECOVERY_BOUND_S
                row["longest_end_to_idle_s"] = max(row["longest_end_to_idle_s"],
                                                   p["after_end_s"])
        return kinds

    @property
    def busy(self) -> bool:
        """A period under way, or its recovery not yet seen."""
        return self._active is not None

    def all_recovered_in_time(self) -> bool:
        return bool(self.done) and self._active is None and all(
            p["after_end_s"] is not None and p["after_end_s"] <= RECOVERY_BOUND_S
            for p in self.done)


# ---- signals ---------------------------------------------------------------------------
def _ignored_signals() -> list[int]:
    """The signals the daemon's policy ignores (headd.daemon.signals), the real-time ones by
    sample: the first, the fourth and the last."""
    from headd.daemon import signals

    named = [getattr(signal, n) for n in signals.IGNORED_SIGNALS if hasattr(signal, n)]
    realtime = ([signal.SIGRTMIN, signal.SIGRTMIN + 3, signal.SIGRTMAX]
                if hasattr(signal, "SIGRTMIN") else [])
    return named + realtime


def _install_signal_policy(daemon: Daemon) -> Callable[[], None]:
    """headd run's signal policy for the run, from the main thread; what puts the
    handlers there were before back."""
    from headd.daemon import signals

    handled = [getattr(signal, n) for n in signals.SHUTDOWN_SIGNALS if hasattr(signal, n)]
    handled += _ignored_signals()
    if hasattr(signal, "SIGRTMIN"):
        handled += list(range(signal.SIGRTMIN, signal.SIGRTMAX + 1))
    before = {s: signal.getsignal(s) for s in set(handled)}
    signals.install(daemon.shutdown)

    def restore() -> None:
        for signum, handler in before.items():
            signal.signal(signum, handler if handler is not None else signal.SIG_DFL)
    return restore


# ---- the run ---------------------------------------------------------------------------
class Soak:
    """One run: :meth:`start`, :meth:`run`, :meth:`stop`, then :meth:`report`."""

    def __init__(self, args: argparse.Namespace) -> None:
        if not args.minutes > 0:
            raise ConfigError(f"--minutes {args.minutes:g}: allowed is a positive number")
        for name in ("drop_rate", "corrupt_rate"):
            if not 0.0 <= getattr(args, name) <= 1.0:
                raise ConfigError(f"--{name.replace('_', '-')} {getattr(args, name):g}: "
                                  "allowed is a probability in [0, 1]")
        self.args = args
        self.duration = args.minutes * 60.0
        self.warm_up_s = self.duration / 6    # the first renderings, OpenCV's, Zenoh's pools
        self.stop_clients = threading.Event()
        self.tally: dict[str, Any] = {"sent": 0, "by_command": {}, "accepted_beyond_limits": 0,
                                      "refusals": [], "client_errors": []}
        self.viewer = {"exact": 0, "wildcard": 0, "answered": 0}
        self.oversized = {label: {"bytes": size, "sent": 0, "ok": 0, "error": 0}
                          for label, size in OVERSIZED.items()}
        self.signals_sent: dict[str, int] = {}
        self.memory: list[tuple[float, float]] = []
        self.rss_start: float | None = None
        self.positions_outside: list[str] = []
        self.ended_early: str | None = None

    def start(self) -> None:
        import zenoh

        from headd.sim.backend import SimStereoCamera
        from headd.sim.scene import build_scene

        self.counter = ExceptionCounter()
        root = logging.getLogger()
        root.addHandler(self.counter)
        self.previous_level = root.level
        if self.previous_level > logging.ERROR or self.previous_level == logging.NOTSET:
            root.setLevel(logging.ERROR)
        self.endpoint = free_endpoint()
        self.tmp = tempfile.mkdtemp(prefix="headd-soak-")
        users = os.path.join(self.tmp, "users.txt")
        with open(users, "w", encoding="utf-8") as f:
            f.write("".join(f"{user}:{password}\n" for user, password in USERS.items()))
        self.head = SimHead(KIEL, WALL_CLOCK, power_on_deg={"pan": 3.0, "tilt": -2.0},
                            unit=getattr(self.args, "unit", 0))
        self.knobs = FaultKnobs(drop_rate=self.args.drop_rate,
                                corrupt_rate=self.args.corrupt_rate, seed=self.args.seed)
        self.server = WatchedPmacServer(self.head, baudrate=115200, faults=self.knobs,
                                        link_path=f"{self.tmp}/ttyTRC")
        self.server.start()
        config = parse_config({
            "head": {"name": HEAD},
            # A noisy line: short timeouts, so that a dropped reply costs 0.1 s, not 0.5.
            "motion": {"backend": "trc", "port": self.server.port, "timeout_s": 0.1,
                       "retries": 1},
            "zenoh": {"listen": [self.endpoint], "users_file": users,
                      "operators": ["operator"]},
            "cameras": {"backend": "none"},
            "daemon": {"explore_on_start": False, "reconnect_initial_s": 0.05,
                       "reconnect_max_s": 0.5}}, source="soak")
        self.motion = TrcController(KIEL, port=self.server.port, baudrate=115200,
                                    timeout_s=0.1, retries=1)
        cameras = SimStereoCamera(KIEL, self.head, build_scene("lab"), clock=WALL_CLOCK)
        self.daemon = SoakDaemon(config, motion=self.motion, cameras=cameras)
        self.restore_signals = _install_signal_policy(self.daemon)
        self.thread = threading.Thread(target=self.daemon.run, name="headd-daemon",
                                       daemon=True)
        self.thread.start()
        if not self.daemon.ready.wait(timeout=120):
            raise RuntimeError(f"the daemon did not start: {self.daemon.error}")
        # One payload of each size for the whole run: the attacker's copies stay two.
        payloads = {label: zenoh.ZBytes(b'{"pad":"' + b"x" * (size - 10) + b'"}')
                    for label, size in OVERSIZED.items()}
        self.watcher = StateWatcher(self.endpoint)
        seed = self.args.seed
        self.clients = [threading.Thread(target=target, args=args, name=name, daemon=True)
                        for name, target, args in (
            ("soak-operator", _command_client, (self.endpoint, self.stop_clients, seed,
                                                self.tally)),
            ("soak-viewer", _viewer_client, (self.endpoint, self.stop_clients, seed,
                                             self.viewer)),
            ("soak-oversized", _oversize_client, (self.endpoint, self.stop_clients,
                                                  payloads, self.oversized)))]
        self.periods = FaultPeriods(self.server, self.daemon, self.duration,
                                    (self.args.drop_rate, self.args.corrupt_rate))
        self.t0 = time.monotonic()
        for client in self.clients:
            client.start()

    def _signal_burst(self) -> None:
        for signum in _ignored_signals():
            os.kill(os.getpid(), signum)
            name = _signal_name(signum)
            self.signals_sent[name] = self.signals_sent.get(name, 0) + 1

    def _sample(self, now: float) -> None:
        if not self.memory or now >= self.memory[-1][0] + max(5.0, self.duration / 60):
            self.memory.append((round(now, 1), round(process_memory_mb()["VmRSS"], 1)))
        if self.rss_start is None and now >= self.warm_up_s:
            self.rss_start = process_memory_mb()["VmRSS"]
        with self.head.lock:                     # the simulated axes' own readings
            for axis in self.head.axes.values():
                deg = axis.spec.to_deg(axis.reported_counts)
                if axis.homed and not axis.spec.min_deg - 0.01 <= deg <= axis.spec.max_deg + 0.01:
                    self.positions_outside.append(f"{axis.spec.name} {deg:.3f} deg")

    def run(self) -> None:
        next_burst = 2.0
        while True:
            now = time.monotonic() - self.t0
            if now >= self.duration and not self.periods.busy:
                break
            if self.daemon.stopping.is_set() or not self.thread.is_alive():
                self.ended_early = f"the daemon stopped after {now:.1f} s: {self.daemon.error}"
                break
            self.periods.step(now)
            if now >= next_burst and now < self.duration:
                self._signal_burst()
                next_burst += 5.0
            self._sample(now)
            time.sleep(0.05)

    def stop(self) -> None:
        """End the clients, read the last figures, stop the daemon and the simulator; after
        a start that failed half way too (then it raises that start's error on)."""
        self.stop_clients.set()
        for client in getattr(self, "clients", []):
            if client.is_alive() or client.ident is not None:
                client.join(timeout=40)
        if hasattr(self, "watcher"):
            self.watcher.close()
        if hasattr(self, "t0"):
            self._last_figures()
        if hasattr(self, "thread"):
            t_stop = time.monotonic()
            self.daemon.shutdown()
            self.thread.join(timeout=10)
            self.shutdown_s = time.monotonic() - t_stop
        if hasattr(self, "server"):
            self.server.stop()
        if hasattr(self, "restore_signals"):
            self.restore_signals()
        if hasattr(self, "counter"):
            logging.getLogger().removeHandler(self.counter)
            logging.getLogger().setLevel(self.previous_level)
        if hasattr(self, "tmp"):
            shutil.rmtree(self.tmp, ignore_errors=True)

    def _last_figures(self) -> None:
        from headd.bus import BusError

        # The last fault must be over before the figures are read.
        d = self.daemon
        deadline = time.monotonic() + 10
        while (d.fault is not None or d.current is not None) and time.monotonic() < deadline:
            time.sleep(0.1)
        self.rss_end = process_memory_mb()["VmRSS"]
        self.rss_start = self.rss_end if self.rss_start is None else self.rss_start
        self.memory.append((round(time.monotonic() - self.t0, 1), round(self.rss_end, 1)))
        self.elapsed = time.monotonic() - self.t0
        self.recovered = d.fault is None and d.stalled is None
        try:
            self.final = d.motion.read_state() if self.recovered and d.motion else {}
        except HeadError:                   # a reply dropped at random: no figure
            self.final = {}
        try:
            client = _login(self.endpoint, "operator")
            try:
                self.status_after = client.call("status", timeout_s=10.0)["mode"]
            finally:
                client.close()
        except BusError as err:
            self.status_after = f"no answer: {err}"


def _signal_name(signum: int) -> str:
    from headd.daemon.signals import signal_name

    return signal_name(signum)


def bench_soak(args: argparse.Namespace) -> dict[str, Any]:
    """The soak (see the module's doc): figures and targets as JSON."""
    soak = Soak(args)
    try:
        soak.start()
        soak.run()
    finally:
        soak.stop()
    return soak_report(soak)


def soak_report(soak: Soak) -> dict[str, Any]:
    """What was injected and sent, what came of it, and the targets."""
    d, server, knobs = soak.daemon, soak.server, soak.knobs
    stats = d.recovery_stats.to_json()
    commands_ok = sum(r["ok"] for r in soak.tally["by_command"].values())
    refusals: dict[str, int] = {}
    for text in soak.tally["refusals"]:
        reason = re.sub(r"-?\d+(\.\d+)?", "N", text)[:80]
        refusals[reason] = refusals.get(reason, 0) + 1
    periods = soak.periods.summary()
    every_fault_recovered = (soak.recovered and stats["recoveries"] >= len(soak.periods.done)
                             and stats["recoveries"] == stats["link_faults"]
                             + stats["homing_lost"])
    growth = soak.rss_end - soak.rss_start
    return {
        "bench": "soak", "machine": machine(), "minutes": soak.args.minutes,
        "seconds": round(soak.elapsed, 1), "seed": soak.args.seed,
        "ended_early": soak.ended_early,
        "faults_injected": {**knobs.injected, "replies": server.line_count,
                            "drop_rate": soak.args.drop_rate,
                            "corrupt_rate_per_reply": soak.args.corrupt_rate,
                            "bytes_sent": server.bytes_out,
                            "corrupted_byte_fraction": round(
                                knobs.injected["corrupted"] / max(1, server.bytes_out), 6)},
        "fault_periods": periods,
        "fault_periods_in_order": [[round(p["begin"] - soak.t0, 1), p["kind"],
                                    p["after_end_s"]] for p in soak.periods.done],
        "commands": {"sent": soak.tally["sent"], "ok": commands_ok,
                     "by_command": soak.tally["by_command"],
                     "refusal_reasons": dict(sorted(refusals.items(),
                                                    key=lambda kv: -kv[1])[:12]),
                     "accepted_beyond_limits": soak.tally["accepted_beyond_limits"],
                     "client_errors": soak.tally["client_errors"][:5]},
        "non_operator": {"user": "viewer", **soak.viewer, "ran": len(d.ran_for_viewer),
                         "ran_examples": d.ran_for_viewer[:5]},
        "oversized_payloads": soak.oversized,
        "signals": {"sent": soak.signals_sent,
                    "policy": "headd run's (headd.daemon.signals), installed for the run: these "
                              "are logged and ignored",
                    "to": "the bench process, which hosts the daemon",
                    "daemon_stopped_by_them": soak.ended_early is not None,
                    "status_after": soak.status_after},
        "recoveries": stats["recoveries"],
        "recovery": stats,
        # The daemon's own measure, from noticing a fault to serving again: it includes
        # the fault period itself.
        "longest_recovery_s": round(max(d.recoveries, default=0.0), 3),
        "recovery_s": [round(r, 3) for r in d.recoveries],
        "longest_end_to_idle_s": max((p["longest_end_to_idle_s"] for p in periods.values()),
                                     default=0.0),
        "moves_sent": server.moves,
        "commands_outside_soft_limits": len(server.moves_outside_limits)
        + soak.tally["accepted_beyond_limits"],
        "moves_outside_soft_limits": server.moves_outside_limits[:5],
        "positions_outside_soft_limits": len(soak.positions_outside),
        "published": {"state_samples": soak.watcher.samples,
                      "in_fault": soak.watcher.in_fault,
                      "positions_outside_soft_limits": soak.watcher.outside_count,
                      "examples": soak.watcher.outside},
        "unhandled_exceptions": soak.counter.count,
        "unhandled_examples": soak.counter.examples,
        "memory_mb": {"start": round(soak.rss_start, 1), "end": round(soak.rss_end, 1),
                      "growth": round(growth, 1), "start_after_s": round(soak.warm_up_s, 1),
                      "what": "resident set of the one process: daemon, simulator, clients",
                      "timeline_s_mb": soak.memory},
        "homed_at_end": bool(soak.final) and all(s.homed for s in soak.final.values()),
        "daemon": {"points_measured": d.points_measured,
                   "transactions": soak.motion.transactions,
                   "failed_transactions": soak.motion.failed_transactions,
                   "resets_detected": soak.motion.resets_detected,
                   "shutdown_s": round(soak.shutdown_s, 3)},
        "targets": _targets(soak, every_fault_recovered),
    }


def _targets(soak: Soak, every_fault_recovered: bool) -> dict[str, bool]:
    server = soak.server
    return {
        "no_commands_outside_soft_limits": not server.moves_outside_limits
        and not soak.tally["accepted_beyond_limits"] and not soak.positions_outside,
        "no_positions_outside_soft_limits_published": soak.watcher.outside_count == 0
        and soak.watcher.samples > 0,
        "no_unhandled_exceptions": soak.counter.count == 0,
        "every_fault_recovered": every_fault_recovered,
        "every_fault_recovered_within_2_s_of_its_end":
            soak.periods.all_recovered_in_time(),
        "memory_growth_under_10_mb": soak.rss_end - soak.rss_start < 10.0,
        "no_command_run_for_a_non_operator": not soak.daemon.ran_for_viewer
        and soak.viewer["answered"] == 0,
        # Dropped at the daemon's message limit before being held whole: no reply at all.
        "oversized_payloads_dropped_unanswered":
            sum(row["ok"] + row["error"] for row in soak.oversized.values()) == 0,
        "served_through_the_signals": soak.ended_early is None
        and soak.status_after == "idle",
    }
