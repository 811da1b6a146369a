"""Who may command the daemon: Zenoh's own login (usrpwd) and access control, over real
sessions on 127.0.0.1 (free ports, multicast scouting off, no scouting delay)."""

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
from headd.bus.messages import CommandError
from headd.config import ConfigError, parse_config, to_toml
from headd.daemon import Daemon
from tests.conftest import ROOT, free_port

USERS = "operator:op-secret\nviewer:view-secret\ngateway:gw-secret\n"
PASSWORDS = {"operator": "op-secret", "viewer": "view-secret", "gateway": "gw-secret"}
# What an idle daemon publishes: its state, and its cameras at cameras.publish_hz and (to
# one who subscribes to them by name: no ** matches the verbatim @live) at the frame rate.
PUBLISHED = {"headd/sim/state", "headd/sim/camera/left", "headd/sim/camera/right",
             "headd/sim/@live/camera/left", "headd/sim/@live/camera/right"}


def guarded_daemon(tmp_path, operators: list[str], routers: list[str] | None = None,
                   endpoint: str | None = None, **sections: dict
                   ) -> Iterator[tuple[Daemon, str, str]]:
    users = tmp_path / "users.txt"
    users.write_text(USERS)
    endpoint = endpoint or f"tcp/127.0.0.1:{free_port()}"
    zenoh = {"listen": [endpoint], "users_file": str(users), "operators": operators,
             **({"routers": routers} if routers else {})}
    (tmp_path / "headd.toml").write_text(to_toml({"zenoh": zenoh}))
    config = parse_config({"zenoh": zenoh, "daemon": {"explore_on_start": False}, **sections})
    d = Daemon(config)
    thread = threading.Thread(target=d.run, daemon=True)
    thread.start()
    try:
        deadline = time.monotonic() + 60
        while not d.ready.wait(timeout=0.1):        # or it ended: say why at once
            assert thread.is_alive() and time.monotonic() < deadline, d.error
        yield d, endpoint, str(tmp_path)
    finally:
        d.shutdown()
        thread.join(timeout=10)


@pytest.fixture
def guarded(tmp_path) -> Iterator[tuple[Daemon, str, str]]:
    yield from guarded_daemon(tmp_path, ["operator"])


def login(endpoint: str, user: str) -> Client:
    return Client("sim", endpoint, user=user, password=PASSWORDS[user])


def targets(d: Daemon) -> dict[str, float]:
    return {n: a.target for n, a in d.motion.head.by_name.items()}


def assert_nothing_ran(d: Daemon, before: dict[str, float]) -> None:
    """No command handler ran: no axis was sent anywhere, no job was taken, no stop
    given, and the bus counted no command (nor one it refused: it never saw any)."""
    time.sleep(0.2)
    assert targets(d) == before
    assert d.current is None and d.jobs.empty() and d.mode == "idle"
    assert not d.cancel.is_set(), "a stop ran"
    assert (d.bus.commands, d.bus.refused) == (0, 0)


# What an adversarial client sent as a user who is not an operator: each of these went
# through the deny rule on headd/sim/cmd/** and moved the head (the last ran all five).
WILDCARDS = [("headd/*/cmd/fixate", {"azimuth_deg": 30, "elevation_deg": 10}),
             ("headd/*/cmd/explore", {}),
             ("headd/s$*/cmd/fixate", {"azimuth_deg": 30, "elevation_deg": 10}),
             ("**/fixate", {"azimuth_deg": 30, "elevation_deg": 10}),
             ("headd/sim/*/status", None),
             ("*/sim/cmd/status", None),
             ("headd/sim/cmd/*", None),
             ("headd/**", None)]


def ask(client: Client, key: str, payload: dict | None, timeout_s: float = 1.0) -> list:
    body = b"" if payload is None else json.dumps(payload).encode()
    return list(client.session.get(key, payload=body, timeout=timeout_s))


def test_a_session_that_does_not_log_in_is_refused(guarded):
    d, endpoint, _ = guarded
    with pytest.raises(BusError, match="cannot reach the daemon"):
        Client("sim", endpoint)
    with pytest.raises(BusError, match="cannot reach the daemon"):
        Client("sim", endpoint, user="operator", password="wrong")


# Each command on its exact key, as an operator would send it.
EXACT = [("fixate", {"azimuth_deg": 30.0, "elevation_deg": 10.0}), ("explore", None),
         ("home", None), ("stop", None), ("status", None)]


def test_an_observer_may_subscribe_but_its_commands_are_refused(guarded):
    """Refused on the way in, not only unanswered: no handler runs (a rule that held back
    only the reply would let the command run, silently)."""
    d, endpoint, _ = guarded
    before = targets(d)
    viewer = Client("sim", endpoint, user="viewer", password="view-secret")
    received = threading.Event()
    sub = viewer.subscribe("headd/sim/state", lambda key, message: received.set())
    try:
        assert received.wait(timeout=5), "the observer receives the state"
        assert viewer.alive()
        for command, payload in EXACT:
            with pytest.raises(BusError, match="access control does not let user 'viewer'"):
                viewer.call(command, payload, timeout_s=1.0)
    finally:
        sub.undeclare()
        viewer.close()
    assert_nothing_ran(d, before)


def test_an_operator_is_accepted(guarded):
    d, endpoint, _ = guarded
    operator = Client("sim", endpoint, user="operator", password="op-secret")
    try:
        assert operator.call("status")["mode"] == "idle"
        assert operator.call("stop")["stopped"] is True
        with pytest.raises(CommandError, match="unknown field 'now'"):   # errors come back
            operator.call("stop", {"now": True})
    finally:
        operator.close()


def test_the_command_line_logs_in_from_a_password_file(guarded):
    d, endpoint, tmp = guarded
    password = os.path.join(tmp, "operator.password")
    with open(password, "w") as f:
        f.write("op-secret\n")
    result = subprocess.run([sys.executable, "-m", "headd", "status", "--json", "--connect",
                             endpoint, "--user", "operator", "--password-file", password],
                            capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["head"] == "sim"
    result = subprocess.run([sys.executable, "-m", "headd", "status", "--connect", endpoint,
                             "--user", "operator"], capture_output=True, text=True, timeout=60,
                            cwd=ROOT)
    assert result.returncode == 2 and "--password-file" in result.stderr


@pytest.mark.parametrize("zenoh,key,words", [
    ({"operators": ["ops"]}, "zenoh.operators", "needs zenoh.users_file"),
    ({"users_file": "/nonexistent/users.txt"}, "zenoh.users_file", "cannot read it"),
    ({"users_file": "USERS", "operators": ["root"]}, "zenoh.operators",
     "\"root\" is not a user of"),
    ({"user": "headd"}, "zenoh.password_file", "go together"),
    ({"routers": ["gw"]}, "zenoh.routers", "needs zenoh.users_file"),
    ({"users_file": "USERS", "routers": ["gw"]}, "zenoh.routers", "\"gw\" is not a user of"),
    ({"users_file": "USERS", "connect": ["tcp/127.0.0.1:7447"]}, "zenoh.connect",
     "let the router connect to the daemon"),
])
def test_access_settings_are_checked_before_anything_opens(tmp_path, zenoh, key, words):
    users = tmp_path / "users.txt"
    users.write_text("ops:x\n")
    zenoh = {k: (str(users) if v == "USERS" else v) for k, v in zenoh.items()}
    with pytest.raises(ConfigError, match=words) as info:
        parse_config({"zenoh": zenoh})
    assert info.value.key == key


@pytest.mark.parametrize("user", ["viewer", "operator"])
def test_no_wildcard_query_runs_a_command(guarded, user):
    d, endpoint, _ = guarded
    before = targets(d)
    client = login(endpoint, user)
    try:
        answered = [key for key, payload in WILDCARDS
                    if [r for r in ask(client, key, payload) if r.ok is not None]]
    finally:
        client.close()
    assert_nothing_ran(d, before)
    assert answered == []
    operator = login(endpoint, "operator")        # and the exact commands still work
    try:
        assert operator.call("status")["bus"]["commands"] == 1
    finally:
        operator.close()


def test_no_one_but_the_daemon_publishes_under_its_prefix(guarded):
    d, endpoint, _ = guarded
    watcher = login(endpoint, "operator")
    samples: list[tuple[str, str, bytes]] = []
    subs = [watcher.session.declare_subscriber(key, lambda s: samples.append(
        (str(s.key_expr), str(s.kind), s.payload.to_bytes())))
        for key in ("**", "headd/sim/@live/**")]
    fakers = [login(endpoint, "viewer"), login(endpoint, "operator")]
    tokens = []
    try:
        deadline = time.monotonic() + 5
        while not PUBLISHED <= {key for key, _, _ in samples}:
            assert time.monotonic() < deadline, "the watcher receives the daemon's state " \
                "and images"
            time.sleep(0.05)
        for faker in fakers:
            for key in ("headd/sim/state", "headd/*/state", "headd/sim/depth/point",
                        "headd/sim/camera/left", "headd/sim/@live/camera/left", "**"):
                faker.session.put(key, b"fake")
            faker.session.delete("headd/sim/state")
            tokens.append(faker.session.liveliness().declare_token("headd/sim/fake"))
        time.sleep(0.5)
        alive = [str(r.ok.key_expr) for r in
                 watcher.session.liveliness().get("headd/sim/**", timeout=1.0) if r.ok]
    finally:
        for token in tokens:
            token.undeclare()
        for sub in subs:
            sub.undeclare()
        for client in [*fakers, watcher]:
            client.close()
    assert [s for s in samples if s[2] == b"fake" or "DELETE" in s[1]] == []
    assert {key for key, _, _ in samples} == PUBLISHED
    assert alive == ["headd/sim/alive"]


@pytest.fixture
def no_operators(tmp_path) -> Iterator[tuple[Daemon, str, str]]:
    yield from guarded_daemon(tmp_path, [])


def test_with_no_operators_every_user_may_command(no_operators):
    d, endpoint, _ = no_operators
    viewer, watcher = login(endpoint, "viewer"), login(endpoint, "gateway")
    fakes = []
    sub = watcher.subscribe("headd/sim/state", lambda key, message: fakes.append(message)
                            if "raw" in message else None)
    before = targets(d)
    try:
        assert viewer.call("status")["mode"] == "idle"
        point = viewer.call("fixate", {"azimuth_deg": 17.0, "elevation_deg": 0.0},
                            timeout_s=30)
        assert point["point"]["z_mm"] == pytest.approx(3805, rel=0.02)
        assert targets(d) != before                                 # the head turned to it
        assert point["point"]["joints_deg"]["pan"] == pytest.approx(17.0, abs=3.0)
        viewer.session.put("headd/sim/state", b"fake")     # ... but still publishes nothing
        time.sleep(0.5)
        assert fakes == []
    finally:
        sub.undeclare()
        viewer.close()
        watcher.close()


# ---- a router between the daemon and its clients ---------------------------------------
ROUTER = textwrap.dedent("""
    import json, sys, time, zenoh
    listen, connect, user, password, users_file, acl = sys.argv[1:7]
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"router"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("listen/endpoints", json.dumps([listen]))
    cfg.insert_json5("connect/endpoints", json.dumps([connect]))
    cfg.insert_json5("transport/auth/usrpwd", json.dumps(
        {"user": user, "password": password, "dictionary_file": users_file}))
    cfg.insert_json5("access_control", json.dumps(json.loads(acl)["access_control"]))
    with zenoh.open(cfg):
        print("READY", flush=True)
        time.sleep(60)
""")


def router_acl(config_file: str) -> str:
    result = subprocess.run([sys.executable, "-m", "headd", "config", "router-acl",
                             "--config", config_file], capture_output=True, text=True,
                            timeout=60, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    return result.stdout


def start_router(daemon_endpoint: str, tmp: str, user: str) -> tuple[subprocess.Popen, str]:
    """A router that connects to the daemon, logging in as ``user``; its clients log in
    to it with the daemon's users file, under the ACL headd prints for it."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    acl = router_acl(os.path.join(tmp, "headd.toml"))
    router = subprocess.Popen([sys.executable, "-c", ROUTER, endpoint, daemon_endpoint, user,
                               PASSWORDS[user], os.path.join(tmp, "users.txt"), acl],
                              stdout=subprocess.PIPE, text=True)
    assert router.stdout.readline().strip() == "READY"
    return router, endpoint


def status_through(endpoint: str, user: str, within_s: float) -> dict:
    deadline = time.monotonic() + within_s
    while True:
        client = login(endpoint, user)
        try:
            return client.call("status", timeout_s=1.0)
        except BusError:
            if time.monotonic() > deadline:
                raise
        finally:
            client.close()


@pytest.fixture
def routed(tmp_path) -> Iterator[tuple[Daemon, str, str]]:
    yield from guarded_daemon(tmp_path, ["operator"], routers=["gateway"])


def test_commands_through_a_router_that_logs_in_to_the_daemon(routed):
    d, endpoint, tmp = routed
    router, via = start_router(endpoint, tmp, "gateway")
    try:
        assert status_through(via, "operator", 10)["mode"] == "idle"
        before = targets(d)
        commands = d.bus.commands
        viewer, watcher = login(via, "viewer"), login(via, "operator")
        samples: list[bytes] = []
        sub = watcher.session.declare_subscriber("headd/sim/**",
                                                 lambda s: samples.append(s.payload.to_bytes()))
        seen = threading.Event()
        viewer_sub = viewer.subscribe("headd/sim/state", lambda key, message: seen.set())
        try:
            assert seen.wait(timeout=5) and viewer.alive()     # the viewer sees the daemon ...
            for key, payload in [*((f"headd/sim/cmd/{c}", p) for c, p in EXACT),
                                 *WILDCARDS]:
                assert ask(viewer, key, payload) == [], key    # ... the router stops it
            viewer.session.put("headd/sim/state", b"fake")
            viewer.session.put("**", b"fake")
            time.sleep(0.5)
            assert samples and b"fake" not in samples      # the state, and no fake
            assert targets(d) == before and d.current is None and not d.cancel.is_set()
            assert (d.bus.commands, d.bus.refused) == (commands, 0)
            assert watcher.call("stop")["stopped"] is True     # an operator's command runs
            assert d.cancel.is_set()
        finally:
            sub.undeclare()
            viewer_sub.undeclare()
            viewer.close()
            watcher.close()
    finally:
        router.kill()
        router.wait()


def test_through_the_router_no_user_poses_as_the_daemons_ros2_node(routed):
    _, endpoint, tmp = routed
    router, via = start_router(endpoint, tmp, "gateway")
    faker, watcher = login(via, "viewer"), login(via, "operator")
    try:
        status_through(via, "operator", 10)
        fake = faker.session.liveliness().declare_token(
            "@ros2_lv/0/abcd/0/0/NN/%/%headd%sim/headd")
        time.sleep(0.5)
        seen = watcher.tokens("@ros2_lv/**", timeout_s=1.0)
        fake.undeclare()
    finally:
        faker.close()
        watcher.close()
        router.kill()
        router.wait()
    assert seen == []


def test_a_router_not_named_in_zenoh_routers_passes_no_command(routed):
    d, endpoint, tmp = routed
    router, via = start_router(endpoint, tmp, "viewer")       # a user, but no router
    try:
        operator = login(via, "operator")
        try:
            received = threading.Event()
            sub = operator.subscribe("headd/sim/state", lambda key, message: received.set())
            assert received.wait(timeout=10), "the state comes through it"
            with pytest.raises(BusError, match="no daemon 'sim' answered stop"):
                operator.call("stop", timeout_s=1.0)
            sub.undeclare()
        finally:
            operator.close()
        assert d.bus.commands == 0 and not d.cancel.is_set()
    finally:
        router.kill()
        router.wait()


def test_the_router_comes_back_to_a_daemon_that_restarts(tmp_path):
    first = guarded_daemon(tmp_path, ["operator"], routers=["gateway"])
    _, endpoint, tmp = next(first)
    again = guarded_daemon(tmp_path, ["operator"], routers=["gateway"], endpoint=endpoint)
    router, via = start_router(endpoint, tmp, "gateway")
    try:
        assert status_through(via, "operator", 10)["mode"] == "idle"
        first.close()                                   # the daemon stops ...
        next(again)                                     # ... and starts on the same endpoint
        assert status_through(via, "operator", 20)["uptime_s"] < 20
    finally:
        first.close()
        again.close()
        router.kill()
        router.wait()


def test_the_router_acl_needs_a_users_file(tmp_path):
    config = tmp_path / "headd.toml"
    config.write_text("[zenoh]\nlisten = []\n")
    result = subprocess.run([sys.executable, "-m", "headd", "config", "router-acl",
                             "--config", str(config)], capture_output=True, text=True,
                            timeout=60, cwd=ROOT)
    assert result.returncode == 2 and result.stdout == ""
    assert "zenoh.users_file is not set" in result.stderr


def test_the_ros2_topics_and_graph_pass_the_access_control(tmp_path):
    """With logins, the daemon's ACL lets out its ROS 2 keys and tokens too (an allow-list
    of its prefix alone would hold them back)."""
    got = threading.Event()
    for _daemon, endpoint, _ in guarded_daemon(tmp_path, ["operator"], ros2={"enabled": True}):
        viewer = login(endpoint, "viewer")
        try:
            tokens = viewer.tokens("@ros2_lv/0/**", timeout_s=3.0)
            assert any("/NN/" in t for t in tokens) and any("/MP/" in t for t in tokens)
            sub = viewer.subscribe_bytes("0/headd/sim/joint_states/**",
                                         lambda key, payload: got.set())
            assert got.wait(timeout=5.0), "no JointState came through the access control"
            sub.undeclare()
        finally:
            viewer.close()
