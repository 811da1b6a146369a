"""``headd bench flood``: ``headd run`` on the simulator, in a process of its own, flooded
with oversized commands from many sessions: its memory over time, and whether it still
answers."""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any

from headd.bench.common import end_process, free_endpoint, machine, process_memory_mb


def _flood_client(endpoint: str, payload: Any, queries: int, timeout_s: float,
                  tally: dict[str, Any], lock: threading.Lock) -> None:
    """One attacker: a Zenoh session of its own sending ``queries`` oversized queries to
    cmd/status, one after the other, and counting what came back."""
    from headd.bus import BusError, Client

    try:
        client = Client("flood", endpoint)
    except BusError as err:
        with lock:
            tally["sessions_refused"] += 1
            tally["examples"].append(str(err)[:120])
        return
    try:
        for _ in range(queries):
            outcome = "no_reply"
            for reply in client.session.get("headd/flood/cmd/status", payload=payload,
                                            timeout=timeout_s):
                if reply.ok is not None:
                    outcome = "ok"
                    continue
                text = reply.err.payload.to_bytes()
                try:
                    error = json.loads(text).get("error", "")
                except ValueError:           # Zenoh's own "Timeout": nothing answered
                    continue
                outcome = "error"
                with lock:
                    tally["error_reply_bytes_max"] = max(tally["error_reply_bytes_max"],
                                                         len(text))
                    if len(tally["examples"]) < 3:
                        tally["examples"].append(error[:160])
            with lock:
                tally[outcome] += 1
    finally:
        client.close()


def _flood_status(endpoint: str, timeout_s: float) -> dict[str, Any] | None:
    """The daemon's status reply, or None when nothing answers."""
    from headd.bus import BusError, Client

    try:
        client = Client("flood", endpoint)
    except BusError:
        return None
    try:
        return client.call("status", timeout_s=timeout_s)
    except BusError:
        return None
    finally:
        client.close()


def _sample_rss(pid: int, t0: float, timeline: list[tuple[float, float]],
                stop: threading.Event) -> None:
    """Append (seconds, VmRSS MB) every 0.25 s until ``stop`` or the process is gone."""
    while not stop.wait(0.25):
        try:
            timeline.append((round(time.monotonic() - t0, 2),
                             round(process_memory_mb(pid)["VmRSS"], 1)))
        except (OSError, KeyError):
            return


def _flood(endpoint: str, args: argparse.Namespace, tally: dict[str, Any]) -> list[float]:
    """The attack, round after round; the seconds each round took."""
    import zenoh

    size = int(args.mb * 1e6)
    # One payload for every query: the attacker's own memory stays one copy.
    payload = zenoh.ZBytes(b'{"pad":"' + b"x" * max(0, size - 10) + b'"}')
    lock = threading.Lock()
    seconds = []
    for _ in range(args.rounds):
        t_round = time.monotonic()
        attackers = [threading.Thread(target=_flood_client, args=(
            endpoint, payload, args.queries, args.timeout, tally, lock), daemon=True)
            for _ in range(args.clients)]
        for thread in attackers:
            thread.start()
        for thread in attackers:
            thread.join(timeout=args.queries * (args.timeout + 5) + 30)
        seconds.append(round(time.monotonic() - t_round, 2))
    return seconds


def _start_flood_daemon(endpoint: str, unit: int = 0) -> tuple[Any, str]:
    """``headd run`` on the simulator, idle, serving on ``endpoint``; and its log file."""
    tmp = tempfile.mkdtemp(prefix="headd-flood-")
    config_path, log_path = os.path.join(tmp, "headd.toml"), os.path.join(tmp, "headd.log")
    with open(config_path, "w", encoding="utf-8") as f:
        f.write(f'[head]\nname = "flood"\n\n[zenoh]\nlisten = ["{endpoint}"]\n\n'
                "[daemon]\nexplore_on_start = false\n")
    with open(log_path, "wb") as log_file:
        daemon = subprocess.Popen([sys.executable, "-m", "headd", "run", "--config",
                                   config_path, "--unit", str(unit)],
                                  stdout=subprocess.DEVNULL, stderr=log_file)
    return daemon, log_path


def bench_flood(args: argparse.Namespace) -> dict[str, Any]:
    """The daemon (``headd run`` on the simulator, in a process of its own) under a flood
    of oversized commands: ``--clients`` Zenoh sessions each send ``--queries`` queries of
    ``--mb`` MB to cmd/status, ``--rounds`` times over; the daemon's resident set is read
    from /proc/<pid>/status through the attack and the idle time after it, beside its
    baseline. Then a normal status must still be answered."""
    from headd.config import ConfigError

    for name in ("clients", "queries", "rounds"):
        if getattr(args, name) < 1:
            raise ConfigError(f"--{name} {getattr(args, name)}: allowed is an integer >= 1")
    if not 0 < args.mb <= 1024:
        raise ConfigError(f"--mb {args.mb:g}: allowed is a number in (0, 1024]")
    endpoint = free_endpoint()
    daemon, log_path = _start_flood_daemon(endpoint, getattr(args, "unit", 0))
    timeline: list[tuple[float, float]] = []
    stop_sampling = threading.Event()
    tally: dict[str, Any] = {"ok": 0, "error": 0, "no_reply": 0, "sessions_refused": 0,
                             "error_reply_bytes_max": 0, "examples": []}
    try:
        deadline = time.monotonic() + 120
        while _flood_status(endpoint, 2.0) is None:
            if daemon.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"the daemon did not start (exit {daemon.poll()}); "
                                   f"see {log_path}")
            time.sleep(0.5)
        time.sleep(args.settle_seconds)
        baseline = process_memory_mb(daemon.pid)["VmRSS"]
        threading.Thread(target=_sample_rss, args=(daemon.pid, time.monotonic(), timeline,
                                                   stop_sampling), daemon=True).start()
        round_s = _flood(endpoint, args, tally)
        after_attack = process_memory_mb(daemon.pid)["VmRSS"]
        time.sleep(args.idle_seconds)
        memory = process_memory_mb(daemon.pid)
        answer = _flood_status(endpoint, 10.0)
    finally:
        stop_sampling.set()
        end_process(daemon)
    with open(log_path, "rb") as f:
        log_text = f.read()
    shutil.rmtree(os.path.dirname(log_path), ignore_errors=True)
    peak = max([rss for _, rss in timeline] + [after_attack, memory["VmRSS"]])
    answered = answer is not None and answer.get("head") == "flood"
    return {
        "bench": "flood", "machine": machine(), "endpoint": endpoint,
        "attack": {"clients": args.clients, "queries_per_client": args.queries,
                   "payload_mb": args.mb, "rounds": args.rounds,
                   "query_timeout_s": args.timeout, "seconds_per_round": round_s},
        "replies": {k: tally[k] for k in ("ok", "error", "no_reply", "sessions_refused",
                                           "error_reply_bytes_max")},
        "reply_examples": tally["examples"],
        "rss_mb": {"baseline": round(baseline, 1), "peak": round(peak, 1),
                   "after_attack": round(after_attack, 1),
                   "after_idle": round(memory["VmRSS"], 1),
                   "idle_seconds": args.idle_seconds,
                   "peak_since_start_vmhwm": round(memory["VmHWM"], 1),
                   "what": "resident set of the headd run process, from /proc/<pid>/status",
                   "timeline_s_mb": timeline},
        "status_after": answered,
        "daemon_exit": daemon.returncode,
        "daemon_log": {"bytes": len(log_text), "tracebacks": log_text.count(b"Traceback")},
        "targets": {"rss_under_300_mb": peak < 300.0, "answers_status_after": answered},
    }
