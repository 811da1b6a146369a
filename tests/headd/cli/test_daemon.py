"""``headd run`` and its clients, run as a user would."""

from __future__ import annotations

import json
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

import pytest

from tests.conftest import ROOT, free_port, headd


def test_run_once_explores_and_prints_the_depth_table(tmp_path):
    from tests.conftest import free_port
    cfg = tmp_path / "small.toml"
    cfg.write_text(f'[zenoh]\nlisten = ["tcp/127.0.0.1:{free_port()}"]\n'
                   '[daemon]\nazimuth = [-16.0, -6.0]\n'
                   '[sim]\ntime = "fast"\n')       # the moves' waits leapt over
    result = headd("run", "--once", "--config", str(cfg), timeout=240)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    assert lines[0].split()[:3] == ["azimuth", "elev", "Z"]
    rows = [line for line in lines[1:-1] if line.strip()]
    assert rows and all(-17 <= float(r.split()[0]) <= -5 for r in rows)
    assert "explored:" in lines[-1]


def test_a_client_without_a_daemon_fails_in_one_line():
    from tests.conftest import free_port
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    result = headd("status", "--connect", endpoint, timeout=60)
    assert result.returncode == 1 and result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and f"cannot reach the daemon at {endpoint}" in lines[0]


def test_fixate_refuses_a_non_finite_direction_before_connecting():
    result = headd("fixate", "nan", "0", "--connect", "tcp/127.0.0.1:1")
    assert result.returncode == 2 and "not a finite number" in result.stderr


# ---- where it listens and connects: --listen, --connect -------------------------------------
@contextmanager
def _headd_run(*args: str) -> Iterator[tuple[subprocess.Popen[str], str]]:
    """``headd run ARGS`` until it says it is serving (that line is yielded); SIGTERM then
    must stop it cleanly."""
    proc = subprocess.Popen([sys.executable, "-m", "headd", "run", *args], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        line = ""
        while "serving on" not in line:
            assert time.monotonic() < deadline and proc.poll() is None, line
            if select.select([proc.stderr], [], [], 1.0)[0]:
                line = proc.stderr.readline()
        yield proc, line.strip()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _idle_config(tmp_path, zenoh: str = "") -> str:
    """The simulator, not exploring, named cli-test, listening where the file says."""
    path = tmp_path / "headd.toml"
    path.write_text(f'[head]\nname = "cli-test"\n[zenoh]\n{zenoh}\n'
                    "[daemon]\nexplore_on_start = false\n")
    return str(path)


def _status(endpoint: str) -> dict | None:
    from headd.bus import BusError, Client

    try:
        client = Client("cli-test", endpoint)
    except BusError:
        return None
    try:
        return client.call("status", timeout_s=5.0)
    except BusError:
        return None
    finally:
        client.close()


def test_run_listens_on_the_listen_endpoints_instead_of_the_configs(tmp_path):
    configured, first, second = (f"tcp/127.0.0.1:{free_port()}" for _ in range(3))
    config = _idle_config(tmp_path, f'listen = ["{configured}"]')
    with _headd_run("--config", config, "--listen", first, "--listen", second) as (_, said):
        assert said == f"headd: head 'cli-test' serving on {first}, {second}"
        for endpoint in (first, second):
            status = _status(endpoint)
            assert status is not None and status["head"] == "cli-test", endpoint
        assert _status(configured) is None


def test_run_connects_to_the_connect_endpoint(tmp_path):
    """A peer listening where --connect says receives the daemon's state: the daemon
    connected to it (scouting is off: it finds nothing by itself)."""
    import zenoh

    peer_endpoint = f"tcp/127.0.0.1:{free_port()}"
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"peer"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("listen/endpoints", json.dumps([peer_endpoint]))
    received = threading.Event()
    with zenoh.open(cfg) as peer:
        peer.declare_subscriber("headd/cli-test/state", lambda sample: received.set())
        config = _idle_config(tmp_path, f'listen = ["tcp/127.0.0.1:{free_port()}"]')
        with _headd_run("--config", config, "--connect", peer_endpoint):
            assert received.wait(timeout=30), "no state sample reached the peer"


@pytest.mark.parametrize("args,words", [
    (["--listen", "tcp/127.0.0.1:99999"],
     '--listen = "tcp/127.0.0.1:99999": port \'99999\' is not in 1-65535: allowed is a Zenoh '
     "endpoint"),
    (["--connect", "127.0.0.1:7447"], '--connect = "127.0.0.1:7447": no PROTOCOL/ in front'),
    (["--listen", "tcp/127.0.0.1:1"] * 17, "--listen given 17 times: allowed is at most 16"),
])
def test_run_refuses_a_bad_endpoint_in_one_line_before_opening_anything(args, words):
    result = headd("run", *args)
    assert result.returncode == 2 and result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"headd run: {words}"), lines


def test_run_refuses_connect_with_logins_as_the_config_would(tmp_path):
    users = tmp_path / "users.txt"
    users.write_text("alice:secret\n")
    config = _idle_config(tmp_path, f'users_file = "{users}"')
    result = headd("run", "--config", config, "--connect", f"tcp/127.0.0.1:{free_port()}")
    assert result.returncode == 2 and result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"headd run: {config} with --connect: zenoh.connect with "
                               "zenoh.users_file"), lines


@pytest.mark.parametrize("given", ["--listen", "the config"])
def test_run_on_a_port_in_use_names_the_endpoint_the_option_and_the_key(tmp_path, given):
    with socket.socket() as taken:               # another program has the port
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        endpoint = f"tcp/127.0.0.1:{taken.getsockname()[1]}"
        if given == "--listen":
            config = _idle_config(tmp_path, f'listen = ["tcp/127.0.0.1:{free_port()}"]')
            result = headd("run", "--config", config, "--listen", endpoint, timeout=60)
        else:
            config = _idle_config(tmp_path, f'listen = ["{endpoint}"]')
            result = headd("run", "--config", config, timeout=60)
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f"headd run: cannot listen on {endpoint}: address already in "
                               "use (another headd, or another program, has it); ")
    if given == "--listen":
        assert lines[0].endswith("; change --listen ENDPOINT (it stands in for zenoh.listen)")
    else:
        assert lines[0].endswith(f"; change zenoh.listen in {config}, or give another with "
                                 "--listen ENDPOINT")


def test_run_with_the_built_in_default_on_a_port_in_use_says_what_can_be_changed():
    """The built-in default listens on 7447, where the suite keeps another Zenoh program
    (tests/conftest.py): headd run without a config says so in one line, with the advice
    the command line gives. There is no file to change: --listen, or a file of one's own."""
    result = headd("run", timeout=60)
    assert result.returncode == 1
    assert result.stderr == (
        "headd run: cannot listen on tcp/127.0.0.1:7447: address already in use (another "
        "headd, or another program, has it; 7447 is also ROS 2's router's, rmw_zenohd: see "
        "ros2.router); give another with --listen ENDPOINT, or set zenoh.listen in a config "
        "file (--config FILE)\n")
