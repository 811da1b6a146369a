"""Who may command the daemon: Zenoh's own login (usrpwd) and access control, over real
sessions on 127.0.0.1 (free ports, multicast scouting off, no scouting delay)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from collections.abc import Iterator

import pytest

from headd.bus import BusError, Client
from headd.config import ConfigError, parse_config
from headd.daemon import Daemon
from tests.conftest import free_port

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.fixture
def guarded(tmp_path) -> Iterator[tuple[Daemon, str, str]]:
    users = tmp_path / "users.txt"
    users.write_text("operator:op-secret\nviewer:view-secret\n")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    config = parse_config({"zenoh": {"listen": [endpoint], "users_file": str(users),
                                     "operators": ["operator"]},
                           "daemon": {"explore_on_start": False}})
    d = Daemon(config)
    thread = threading.Thread(target=d.run, daemon=True)
    thread.start()
    assert d.ready.wait(timeout=60), d.error
    yield d, endpoint, str(tmp_path)
    d.shutdown()
    thread.join(timeout=10)


def test_a_session_that_does_not_log_in_is_refused(guarded):
    d, endpoint, _ = guarded
    with pytest.raises(BusError, match="cannot reach the daemon"):
        Client("sim", endpoint)
    with pytest.raises(BusError, match="cannot reach the daemon"):
        Client("sim", endpoint, user="operator", password="wrong")


def test_an_observer_may_subscribe_but_its_commands_are_refused(guarded):
    d, endpoint, _ = guarded
    before = {n: a.target for n, a in d.motion.head.by_name.items()}
    viewer = Client("sim", endpoint, user="viewer", password="view-secret")
    received = threading.Event()
    sub = viewer.subscribe("headd/sim/state", lambda key, message: received.set())
    try:
        assert received.wait(timeout=5), "the observer receives the state"
        assert viewer.alive()
        for command in ("home", "stop", "status"):
            with pytest.raises(BusError, match="access control does not let user 'viewer'"):
                viewer.call(command, timeout_s=1.0)
    finally:
        sub.undeclare()
        viewer.close()
    assert {n: a.target for n, a in d.motion.head.by_name.items()} == before
    assert d.current is None


def test_an_operator_is_accepted(guarded):
    d, endpoint, _ = guarded
    operator = Client("sim", endpoint, user="operator", password="op-secret")
    try:
        assert operator.call("status")["mode"] == "idle"
        assert operator.call("stop")["stopped"] is True
    finally:
        operator.close()


def test_the_command_line_logs_in_from_a_password_file(guarded):
    d, endpoint, tmp = guarded
    password = os.path.join(tmp, "operator.password")
    with open(password, "w") as f:
        f.write("op-secret\n")
    result = subprocess.run([sys.executable, "-m", "headd", "status", "--connect", endpoint,
                             "--user", "operator", "--password-file", password],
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
])
def test_access_settings_are_checked_before_anything_opens(tmp_path, zenoh, key, words):
    users = tmp_path / "users.txt"
    users.write_text("ops:x\n")
    zenoh = {k: (str(users) if v == "USERS" else v) for k, v in zenoh.items()}
    with pytest.raises(ConfigError, match=words) as info:
        parse_config({"zenoh": zenoh})
    assert info.value.key == key
