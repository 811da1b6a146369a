"""The daemon on real Zenoh sessions over 127.0.0.1 (free ports, scouting off)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Iterator

import pytest

from headd.bus import BusError, Client
from headd.bus.messages import SCHEMA_DEPTH_POINT, CommandError
from headd.config import parse_config
from headd.daemon import Daemon
from tests.conftest import ROOT, free_port, start_router


def start_daemon(listen: list[str], connect: list[str] | None = None,
                 **daemon_keys: object) -> tuple[Daemon, threading.Thread]:
    config = parse_config({"zenoh": {"listen": listen, "connect": connect or []},
                           "daemon": {"explore_on_start": False, **daemon_keys}})
    daemon = Daemon(config)
    thread = threading.Thread(target=daemon.run, daemon=True)
    thread.start()
    assert daemon.ready.wait(timeout=60), daemon.error
    return daemon, thread


@pytest.fixture
def daemon() -> Iterator[tuple[Daemon, str]]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    d, thread = start_daemon([endpoint])
    yield d, endpoint
    d.shutdown()
    thread.join(timeout=10)


def client_for(endpoint: str) -> Client:
    return Client("sim", endpoint)


SUBSCRIBER = textwrap.dedent("""
    import json, sys, time, zenoh
    endpoint, keyexpr, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"client"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
    with zenoh.open(cfg) as session:
        sub = session.declare_subscriber(keyexpr, lambda s: print(
            s.payload.to_bytes().decode(), flush=True))
        print("READY", flush=True)
        time.sleep(seconds)
""")


def test_another_process_receives_the_depth_points_measured(daemon):
    d, endpoint = daemon
    sub = subprocess.Popen([sys.executable, "-c", SUBSCRIBER, endpoint,
                            "headd/sim/depth/point", "40"], stdout=subprocess.PIPE, text=True)
    try:
        assert sub.stdout.readline().strip() == "READY"
        client = client_for(endpoint)
        reply = client.call("explore", {"azimuth": [-16, -6], "elevation": [0, 0]})
        assert reply["accepted"] and reply["job"] >= 1
        deadline = time.monotonic() + 90
        while d.current is not None or not d.jobs.empty():
            assert time.monotonic() < deadline, "exploration did not finish"
            time.sleep(0.2)
        client.close()
        assert d.last_result.points, d.last_result.outcome
        received = []
        while len(received) < len(d.last_result.points):
            line = sub.stdout.readline()
            assert line, "subscriber ended early"
            received.append(json.loads(line))
    finally:
        sub.kill()
        sub.wait()
    for message, point in zip(received, d.last_result.points, strict=True):
        assert message["schema"] == SCHEMA_DEPTH_POINT
        assert message["z_mm"] == pytest.approx(point.z_mm, abs=0.01)
        assert message["azimuth_deg"] == pytest.approx(point.azimuth_deg, abs=1e-4)
        assert message["cues"]["vergence"]["sigma_mm"] > 0
        assert set(message["cues"]) == {"vergence", "sd", "fs"}
        assert message["cues"]["fs"]["z_mm"] is None and message["cues"]["fs"]["reason"]
        sd = message["cues"]["sd"]
        assert sd["z_mm"] is None or abs(sd["z_mm"] - point.z_mm) < 0.1 * point.z_mm
        assert message["fused"]["z_mm"] == pytest.approx(point.z_mm, rel=0.01)
        assert isinstance(message["t"], float) and message["job"] == reply["job"]


def test_state_carries_the_pairs_skew_and_status_the_cameras(daemon):
    d, endpoint = daemon
    client = client_for(endpoint)
    states: list[dict] = []
    sub = client.subscribe("headd/sim/state", lambda key, message: states.append(message))
    try:
        before = client.call("status")["cameras"]
        assert before["pairs"] == 0 and before["skew_s"] is None    # nothing grabbed yet
        client.call("fixate", {"azimuth_deg": 17.0, "elevation_deg": 0.0}, timeout_s=30)
        cameras = client.call("status")["cameras"]
        deadline = time.monotonic() + 5
        while not states or states[-1]["skew_s"] is None:
            assert time.monotonic() < deadline, "a state with the last pair's skew"
            time.sleep(0.05)
    finally:
        sub.undeclare()
        client.close()
    # The simulator exposes both cameras at once; its pairs all pass the default limit.
    assert cameras["backend"] == "sim" and cameras["pairs"] > 0 and cameras["dropped"] == 0
    assert cameras["skew_s"] == 0.0 and cameras["max_skew_s"] == pytest.approx(1 / 25)
    assert cameras["controls"] is None              # simulated cameras take none
    assert states[-1]["skew_s"] == 0.0 and "skew_s" in states[0]


@pytest.mark.parametrize("command,payload,words", [
    ("fixate", b"{not json", "not JSON"),
    ("fixate", b"[1, 2]", "JSON object"),
    ("fixate", b'{"azimuth_deg": 10}', "missing field 'elevation_deg'"),
    ("fixate", b'{"azimuth_deg": 10, "elevation_deg": 0, "speed": 3}', "unknown field 'speed'"),
    ("fixate", b'{"azimuth_deg": "ten", "elevation_deg": 0}', "azimuth_deg must be a number"),
    ("fixate", b'{"azimuth_deg": true, "elevation_deg": 0}', "azimuth_deg must be a number"),
    ("fixate", b'{"azimuth_deg": NaN, "elevation_deg": 0}', "NaN"),
    ("fixate", b'{"azimuth_deg": 1e400, "elevation_deg": 0}', "finite"),
    ("fixate", b'{"azimuth_deg": 150, "elevation_deg": 0}', "outside what the head can reach"),
    ("fixate", b'{"azimuth_deg": 0, "elevation_deg": 60}',
     "fixate: elevation: tilt 60 deg is outside its soft limits [-45, 45] deg"),
    ("explore", b'{"azimuth": [10, -10]}', "not in order"),
    ("explore", b'{"azimuth": [-200, 0]}',
     "explore: azimuth [-200, 0]: pan -200 deg is outside its soft limits [-90, 90] deg"),
    ("explore", b'{"azimuth": [100, 110]}',
     "explore: azimuth [100, 110]: pan 100 deg is outside its soft limits [-90, 90] deg"),
    ("explore", b'{"azimuth": 5}', "[low, high]"),
    ("explore", b'{"elevation": [0, 60]}',
     "explore: elevation [0, 60]: tilt 60 deg is outside its soft limits [-45, 45] deg"),
    ("explore", b'{"elevation": [-50, 0]}',
     "explore: elevation [-50, 0]: tilt -50 deg is outside its soft limits [-45, 45] deg"),
    ("explore", b'{"region": [0, 1]}', "unknown field 'region'"),
    ("stop", b'{"now": true}', "unknown field 'now'"),
    ("home", b'"please"', "JSON object"),
    ("status", b"\xff\xfe", "not UTF-8"),
    # Found by fuzzing: each was an internal error with a traceback in the log, or echoed
    # the bad value whole.
    ("fixate", b'{"azimuth_deg": 1' + b"0" * 400 + b', "elevation_deg": 0}',
     "azimuth_deg must be finite, not 1000000000"),
    ("explore", b'{"azimuth": [1' + b"0" * 400 + b', 0]}', "azimuth[0] must be finite"),
    ("fixate", b"[" * 999 + b"]" * 999, "nests deeper than 8 levels"),
    ("fixate", b'{"azimuth_deg": ' + b"[" * 999 + b"]" * 999 + b"}", "nests deeper than 8"),
    ("explore", b'{"azimuth": ' + b"[" * 20 + b"]" * 20 + b"}", "nests deeper than 8 levels"),
    ("status", b'{"' + b"k" * 3000 + b'": 1}', "unknown field 'kkkkkkkk"),
    ("fixate", b'{"azimuth_deg": "' + b"x" * 3000 + b'", "elevation_deg": 0}',
     'azimuth_deg must be a number, not "xxxxxxx'),
    ("status", b'{"pad": "' + b"x" * 5000 + b'"}', "the payload is 5011 bytes; at most 4096"),
    ("fixate", b" " * 4000 + b'{"azimuth_deg": 0, "elevation_deg": 0}' + b" " * 100,
     "at most 4096 are accepted"),
])
def test_bad_commands_get_an_error_reply_and_nothing_moves(daemon, caplog, command, payload,
                                                           words):
    d, endpoint = daemon
    before = {n: (a.target, a.actual) for n, a in d.motion.head.by_name.items()}
    session_client = client_for(endpoint)
    try:
        replies = list(session_client.session.get(f"headd/sim/cmd/{command}", payload=payload,
                                                  timeout=5.0))
    finally:
        session_client.close()
    assert len(replies) == 1 and replies[0].err is not None
    error = json.loads(replies[0].err.payload.to_bytes())
    assert error["ok"] is False and error["schema"] == "headd/error/1"
    assert words in error["error"]
    assert len(error["error"]) < 200          # a bad value is named, not sent back whole
    assert "internal error" not in error["error"]
    assert [r.getMessage() for r in caplog.records if r.exc_info] == []     # no traceback
    assert d.current is None
    time.sleep(0.2)
    after = {n: (a.target, a.actual) for n, a in d.motion.head.by_name.items()}
    assert after == before


@pytest.mark.parametrize("key", ["headd/*/cmd/fixate", "headd/s$*/cmd/fixate", "**/fixate",
                                 "headd/sim/*/status", "*/sim/cmd/status", "headd/sim/cmd/*",
                                 "headd/**", "headd/sim/cmd/fixate/**"])
def test_a_query_that_is_not_exactly_one_command_key_runs_nothing(daemon, key):
    """Without access control too: a wildcard query reaches every queryable it meets."""
    d, endpoint = daemon
    before = {n: a.target for n, a in d.motion.head.by_name.items()}
    client = client_for(endpoint)
    try:
        replies = list(client.session.get(key, payload=json.dumps(
            {"azimuth_deg": 30, "elevation_deg": 10}).encode(), timeout=2.0))
        time.sleep(0.2)
        assert {n: a.target for n, a in d.motion.head.by_name.items()} == before
        assert d.current is None and d.jobs.empty() and not d.cancel.is_set()
        assert replies and all(r.err is not None for r in replies)
        for reply in replies:
            error = json.loads(reply.err.payload.to_bytes())["error"]
            assert "not a command key" in error and "no wildcards" in error
        assert d.bus.commands == 0 and d.bus.refused == len(replies)
        assert client.call("status")["bus"]["refused"] == len(replies)   # exact: it runs
    finally:
        client.close()


def test_commands_work_and_busy_is_refused(daemon):
    d, endpoint = daemon
    client = client_for(endpoint)
    try:
        status = client.call("status")
        assert status["mode"] == "idle" and set(status["axes"]) == {
            "pan", "tilt", "left_vergence", "right_vergence"}
        client.call("explore", {"azimuth": [-40, 40]})
        with pytest.raises(CommandError, match="busy"):
            client.call("fixate", {"azimuth_deg": 0, "elevation_deg": 0})
        stopped = client.call("stop")
        assert stopped["stopped"] is True
        deadline = time.monotonic() + 5
        while d.current is not None:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        # The crate in front of the right side of the room, 3.7 m away.
        point = client.call("fixate", {"azimuth_deg": 17.0, "elevation_deg": 0.0}, timeout_s=30)
        assert point["point"]["z_mm"] == pytest.approx(3805, rel=0.02)
        homed = client.call("home", timeout_s=60)
        assert all(a["homed"] for a in homed["axes"].values())
    finally:
        client.close()


def test_every_vergence_cycle_of_a_fixation_is_published(daemon):
    """headd/<head>/vergence: one sample per cycle of the loop, coarse to fine, the last
    one converged."""
    d, endpoint = daemon
    client = client_for(endpoint)
    samples: list[dict] = []
    subscriber = client.subscribe("headd/sim/vergence",
                                  lambda key, message: samples.append(message))
    try:
        time.sleep(0.3)                     # the subscription reaches the daemon
        point = client.call("fixate", {"azimuth_deg": 17.0, "elevation_deg": 0.0},
                            timeout_s=30)["point"]
        deadline = time.monotonic() + 5
        while len(samples) < point["cycles"] and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        subscriber.undeclare()
        client.close()
    assert len(samples) == point["cycles"] > 0
    assert samples[0]["level"] == 4 and samples[-1]["level"] == 0
    assert samples[-1]["converged"] and not any(m["converged"] for m in samples[:-1])
    assert all(m["head"] == "sim" and isinstance(m["command_deg"], float) for m in samples)


def test_liveliness_token_disappears_within_a_second_of_stopping():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    d, thread = start_daemon([endpoint])
    watcher = Client("sim", endpoint, mode="peer")
    try:
        deadline = time.monotonic() + 5
        while not watcher.alive(timeout_s=0.5):     # a new peer learns the token first
            assert time.monotonic() < deadline, "the token never appeared"
        gone = threading.Event()
        token_sub = watcher.session.liveliness().declare_subscriber(
            "headd/sim/alive", lambda s: gone.set() if str(s.kind).endswith("DELETE") else None)
        t0 = time.monotonic()
        d.shutdown()
        assert gone.wait(timeout=5.0)
        assert time.monotonic() - t0 < 1.0
        thread.join(timeout=10)
        token_sub.undeclare()
        assert not watcher.alive(timeout_s=0.5)
    finally:
        watcher.close()


def status_via(endpoint: str, within_s: float) -> dict:
    deadline = time.monotonic() + within_s
    while True:
        try:
            client = client_for(endpoint)
            try:
                return client.call("status", timeout_s=2.0)
            finally:
                client.close()
        except BusError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def test_a_router_between_daemon_and_client():
    router_endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = start_router(router_endpoint)
    try:
        d, thread = start_daemon([], connect=[router_endpoint])
        try:
            assert status_via(router_endpoint, 10)["head"] == "sim"
        finally:
            d.shutdown()
            thread.join(timeout=10)
    finally:
        router.kill()
        router.wait()


def test_daemon_started_before_its_router_joins_when_it_comes_up():
    router_endpoint = f"tcp/127.0.0.1:{free_port()}"
    d, thread = start_daemon([], connect=[router_endpoint])
    try:
        router = start_router(router_endpoint)
        try:
            assert status_via(router_endpoint, 20)["mode"] == "idle"
        finally:
            router.kill()
            router.wait()
    finally:
        d.shutdown()
        thread.join(timeout=10)


def test_a_client_that_cannot_reach_the_daemon_says_so():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with pytest.raises(BusError, match=f"cannot reach the daemon at {endpoint}"):
        Client("sim", endpoint)


def test_explore_client_shows_progress_and_prints_the_table(daemon, tmp_path):
    d, endpoint = daemon
    result = subprocess.run([sys.executable, "-m", "headd", "explore", "--connect", endpoint,
                             "--azimuth", "-16:-6", "--seconds", "120", "--out", str(tmp_path)],
                            capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stderr
    assert "view 1/1" in result.stderr and "[" in result.stderr       # the progress bar
    lines = result.stdout.strip().splitlines()
    assert lines[0].split()[:3] == ["azimuth", "elev", "Z"]
    assert len(lines) - 3 == len(d.last_result.points) > 0
    figure = tmp_path / "explore.png"                        # and its polar depth plot
    assert lines[-1] == f"polar plot: {figure}" and figure.stat().st_size > 0


def test_stop_ends_homing_at_once_and_frees_the_daemon(daemon):
    d, endpoint = daemon
    client = client_for(endpoint)
    try:
        d.motion.move({"pan": 60.0})
        d.motion.wait_in_position(["pan"], timeout_s=5)
        outcome: dict = {}
        homing = threading.Thread(target=lambda: outcome.update(
            error=pytest.raises(CommandError, client.call, "home", timeout_s=20)))
        homing.start()
        time.sleep(0.3)
        t0 = time.monotonic()
        client.call("stop")
        homing.join(timeout=10)
        assert not homing.is_alive() and time.monotonic() - t0 < 3.0
        assert "stopped" in str(outcome["error"].value)
        assert client.call("status")["mode"] == "idle"
        assert not d.motion.read_state()["pan"].homed        # stopped half-way, as asked
    finally:
        client.close()


def test_a_stopped_exploration_ends_the_waiting_client(daemon):
    d, endpoint = daemon
    proc = subprocess.Popen([sys.executable, "-m", "headd", "explore", "--connect", endpoint,
                             "--azimuth", "-50:50", "--seconds", "60", "--no-plot"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 30
        while d.current is None:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        time.sleep(1.0)
        client = client_for(endpoint)
        client.call("stop")
        client.close()
        out, err = proc.communicate(timeout=15)
        assert proc.returncode == 1
        assert "stopped" in out.splitlines()[-1]
    finally:
        if proc.poll() is None:
            proc.kill()


def test_a_daemon_without_cameras_serves_and_refuses_to_explore():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    config = parse_config({"zenoh": {"listen": [endpoint]}, "cameras": {"backend": "none"}})
    d = Daemon(config)                       # explore_on_start is true: it must not crash
    thread = threading.Thread(target=d.run, daemon=True)
    thread.start()
    assert d.ready.wait(timeout=60), d.error
    client = client_for(endpoint)
    try:
        assert client.call("status")["mode"] == "idle"
        with pytest.raises(CommandError, match="no cameras"):
            client.call("explore")
    finally:
        client.close()
        d.shutdown()
        thread.join(timeout=10)


def test_every_message_schema_is_documented():
    from headd.bus import messages
    doc = open(os.path.join(ROOT, "docs", "messages.md")).read()
    schemas = [v for k, v in vars(messages).items() if k.startswith("SCHEMA_")]
    assert schemas
    for schema in schemas:
        assert f"## {schema}" in doc, schema


def test_a_daemon_that_does_not_answer_is_no_answer_not_a_crash():
    """A queryable that holds its query (a daemon that hangs): Zenoh ends the query with an
    error reply of its own ("Timeout", not JSON), which is no answer from the daemon."""
    from headd.bus.session import BusSettings, open_session

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    held: list = []
    hung = open_session(BusSettings(listen=(endpoint,)))
    queryable = hung.declare_queryable("headd/sim/cmd/status", held.append)
    client = Client("sim", endpoint)
    try:
        with pytest.raises(BusError, match="no daemon 'sim' answered status"):
            client.call("status", timeout_s=0.5)
        assert held, "the query did not reach the silent queryable"
    finally:
        client.close()
        held.clear()
        queryable.undeclare()
        hung.close()


def test_a_client_session_listens_nowhere_unless_told_to():
    """A client session given only where to connect opens beside another Zenoh program on
    127.0.0.1:7447 (the suite keeps one there, tests/conftest.py, unless another program
    had it and has since gone) and reaches its peer, and leaves 7447 as it found it; it
    once listened on 7447 by default, and could not open. A peer's default is still the
    daemon's [zenoh] listen."""
    from headd.bus.session import BusSettings, open_session
    from headd.config import ZenohSection
    from tests.conftest import ZENOH_DEFAULT_PORT

    taken = _listened_on(ZENOH_DEFAULT_PORT)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    server = open_session(BusSettings(mode="peer", listen=(endpoint,)))
    queryable = server.declare_queryable("iso/where", lambda q: q.reply("iso/where", b"here"))
    try:
        client = open_session(BusSettings(mode="client", connect=(endpoint,)))
        try:
            replies = [r.ok.payload.to_bytes() for r in client.get("iso/where", timeout=10)
                       if r.ok is not None]
            if not taken:                   # free before: the client did not take it
                assert not _listened_on(ZENOH_DEFAULT_PORT)
        finally:
            client.close()
    finally:
        queryable.undeclare()
        server.close()
    assert replies == [b"here"]
    assert BusSettings(mode="client", connect=(endpoint,)).listen == ()
    assert BusSettings(mode="client", listen=(endpoint,)).listen == (endpoint,)
    assert BusSettings().listen == ZenohSection().listen == ("tcp/127.0.0.1:7447",)
    assert BusSettings(mode="peer", listen=()).listen == ()


def _asking_while_closing(bus) -> list[BaseException]:
    """``bus`` closed while another thread asks, over and over, whether anyone subscribes
    to a camera topic: what either thread raised."""
    from headd.bus.service import CAMERA_TOPICS

    failures: list[BaseException] = []
    closed = threading.Event()

    def ask() -> None:
        try:
            while not closed.is_set():
                bus.matching(CAMERA_TOPICS[0])
        except BaseException as err:         # the test reports it
            failures.append(err)

    asker = threading.Thread(target=ask)
    asker.start()
    time.sleep(0.05)
    try:
        bus.close()
    except BaseException as err:
        failures.append(err)
    finally:
        closed.set()
        asker.join(timeout=5)
    return failures


def test_asking_whether_anyone_subscribes_while_the_bus_closes():
    # The image thread asks a camera publisher's matching status while the daemon closes
    # the bus; the two once met in the publisher ("Already borrowed" in both, and the
    # process aborted at exit: test_daemon's SIGTERM test; headd run, 4 runs in about
    # 200, three side by side).
    from headd.bus import Bus, BusSettings
    from headd.bus.service import CAMERA_TOPICS

    for _ in range(10):
        bus = Bus("race", BusSettings(listen=(f"tcp/127.0.0.1:{free_port()}",)))
        bus.open()
        assert _asking_while_closing(bus) == []
        assert bus.matching(CAMERA_TOPICS[0]) is False


def _listened_on(port: int) -> bool:
    """Whether something listens on 127.0.0.1:``port``."""
    import socket

    try:
        with socket.create_connection(("127.0.0.1", port), timeout=5):
            return True
    except ConnectionRefusedError:
        return False
