"""The client commands' output for a person, and ``--json`` for the machine (issue 32, item
3 and Done-when 2): the real ``headd`` against a real ``headd run`` of the simulated head
(cameras too) on Zenoh loopback. On main they printed the reply's JSON (``status`` ~100
lines), ``--json`` was no option, ``watch`` cut each line at 160 characters of JSON and had
no ``--rate``."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from headd.bus import Client
from headd.drivers.model import head_model
from tests.conftest import ROOT, free_port, headd, until_serving

HEAD = "words"
AXES = ("pan", "tilt", "left_vergence", "right_vergence")
MOST_LINES = 25


def sim_config(directory: Path) -> tuple[Path, str]:
    """A config of the simulator on the fast clock, not exploring, and its endpoint."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    config = directory / "headd.toml"
    config.write_text(f'[head]\nname = "{HEAD}"\n[zenoh]\nlisten = ["{endpoint}"]\n'
                      '[daemon]\nexplore_on_start = false\n[sim]\ntime = "fast"\n')
    return config, endpoint


@contextmanager
def headd_run(directory: Path, *args: str) -> Iterator[str]:
    """``headd run ARGS`` of :func:`sim_config` until the block ends: its endpoint."""
    config, endpoint = sim_config(directory)
    proc = subprocess.Popen([sys.executable, "-m", "headd", "run", "--config", str(config),
                             *args], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    try:
        lines = until_serving(proc)
        assert lines and "serving on" in lines[-1], lines
        # Its journal goes on (a line a command): read, or the pipe fills up.
        threading.Thread(target=proc.stderr.read, daemon=True).start()
        yield endpoint
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.fixture(scope="module")
def endpoint(tmp_path_factory) -> Iterator[str]:
    with headd_run(tmp_path_factory.mktemp("words")) as endpoint:
        yield endpoint


def client_run(endpoint: str, *args: str, timeout: float = 90.0, progress: bool = False,
               head: str = HEAD) -> list[str]:
    """``headd ARGS`` against the daemon: its lines (it must succeed, stderr empty unless
    it shows ``progress`` there)."""
    result = headd(*args, "--head", head, "--connect", endpoint, timeout=timeout)
    assert result.returncode == 0 and (progress or result.stderr == ""), result.stderr
    return result.stdout.splitlines()


def call(endpoint: str, command: str, payload: dict | None = None) -> dict:
    client = Client(HEAD, endpoint)
    try:
        return client.call(command, payload, timeout_s=60)
    finally:
        client.close()


def shape(value: object) -> object:
    """A JSON value's structure: each object's keys with their values' shapes, a list's
    elements' shapes, and for the rest the type (null apart)."""
    if isinstance(value, dict):
        return {k: shape(v) for k, v in value.items()}
    if isinstance(value, list):
        return [shape(v) for v in value]
    return type(value).__name__


def documented(title: str) -> dict:
    """The JSON example under ``## {title}`` in docs/messages.md."""
    text = (Path(ROOT) / "docs" / "messages.md").read_text()
    section = text.split(f"## {title}\n", 1)[1]
    return json.loads(section.split("```json\n", 1)[1].split("```", 1)[0])


# ---- status ---------------------------------------------------------------------------------
def test_status_is_a_short_table_of_the_mode_each_axis_the_cameras_and_calibration(endpoint):
    lines = client_run(endpoint, "status")
    truth = call(endpoint, "status")
    assert len(lines) <= MOST_LINES, lines
    assert lines[0].startswith(f"head {HEAD}: idle, up "), lines[0]
    assert "running: nothing" in lines[1], lines[1]
    header = next(i for i, line in enumerate(lines) if line.split()[:2] == ["axis", "position"])
    rows = {line.split()[0]: line for line in lines[header + 1:header + 1 + len(AXES)]}
    assert set(rows) == set(AXES), lines
    for name, row in rows.items():
        low, high = truth["limits_deg"][name]
        cells = row.split()
        assert float(cells[1]) == pytest.approx(truth["axes"][name]["position_deg"], abs=0.001)
        assert f"[{low:g}, {high:g}]" in row and cells[4] == "yes" and "in position" in row, row
    assert any(line.startswith("cameras: sim, ") for line in lines), lines
    assert any(line.startswith("calibration: none") for line in lines), lines
    assert truth["calibration"] is None


def test_status_names_the_calibration_the_cameras_are_remapped_by(tmp_path):
    cal = tmp_path / "cal.toml"
    made = headd("calibrate", "cameras", "--unit", "0", "--config",
                 str(sim_config(tmp_path)[0]), "--out", str(cal), timeout=240)
    assert made.returncode == 0, made.stderr
    with headd_run(tmp_path, "--calibration", str(cal)) as endpoint:
        lines = client_run(endpoint, "status")
        reply = call(endpoint, "status")["calibration"]
    assert reply["file"] == str(cal) and reply["head"] == HEAD and not reply["kinematics"]
    assert reply["image_size"] == [512, 480] and reply["model"] == "kiel"
    assert reply["cameras"], reply              # what the file says it was made on
    assert (f"calibration: {cal} (cameras only; made on {reply['cameras']}, {reply['date']})"
            in lines), lines
    assert len(lines) <= MOST_LINES


def test_status_says_the_fault_and_then_the_recovery(pmac_server):
    """The daemon on the trc driver over the simulator's pty: the cable pulled, status
    shows the mode and the fault's reason; back, the recovery counted."""
    from headd.config import parse_config
    from headd.daemon import Daemon

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    d = Daemon(parse_config({
        "zenoh": {"listen": [endpoint]}, "daemon": {"explore_on_start": False,
                                                    "reconnect_initial_s": 0.05,
                                                    "reconnect_max_s": 0.4},
        "motion": {"backend": "trc", "port": pmac_server.port, "timeout_s": 0.2}}))
    thread = threading.Thread(target=d.run, daemon=True)
    thread.start()
    try:
        assert d.ready.wait(timeout=60), d.error
        pmac_server.disconnect()
        wait_for(lambda: d.fault is not None, 10, "the fault")
        lines = client_run(endpoint, "status", head="sim")
        assert len(lines) <= MOST_LINES and lines[0].startswith("head sim: fault, "), lines
        assert any(re.match(r"fault: serial link \S+ lost: .* \(\d+ failed attempts to "
                            r"recover\)$", line) for line in lines), lines
        pmac_server.reconnect()
        wait_for(lambda: d.fault is None and d.mode.value == "idle", 20, "the recovery")
        lines = client_run(endpoint, "status", head="sim")
        assert lines[0].startswith("head sim: idle, ") and not any(
            line.startswith("fault:") for line in lines), lines
        assert any(line.startswith("since start: 1 link faults, 0 homings lost, 1 recoveries")
                   for line in lines), lines
    finally:
        d.shutdown()
        thread.join(timeout=10)


def wait_for(condition, within_s: float, what: str) -> None:
    deadline = time.monotonic() + within_s
    while not condition():
        assert time.monotonic() < deadline, f"{what} within {within_s:g} s"
        time.sleep(0.02)


def test_status_json_is_the_daemons_reply(endpoint):
    printed = json.loads("\n".join(client_run(endpoint, "status", "--json")))
    reply = call(endpoint, "status")
    assert shape(printed) == shape(reply)
    assert printed["schema"] == "headd/reply/1" and printed["command"] == "status"
    assert set(printed) == set(documented("headd/reply/1 (the reply to `cmd/status`)"))


# ---- fixate ---------------------------------------------------------------------------------
def test_fixate_says_where_it_fixated_and_why_that_is_not_the_direction_asked(endpoint):
    """``fixate 17 0`` fixates azimuth ~18.9: the head aims the right camera along the
    direction asked, and a depth point's direction is from the cyclopean point, half the
    baseline beside that line of sight (kiel's 250 mm baseline: 125 mm)."""
    lines = client_run(endpoint, "fixate", "17", "0")
    assert 2 <= len(lines) <= MOST_LINES, lines
    got = re.match(r"fixated azimuth (-?[\d.]+), elevation (-?[\d.]+) deg: Z ([\d.]+) m "
                   r"\(fused [\d.]+ ± [\d.]+ m, true ([\d.]+) m\); \d+ vergence cycles", lines[0])
    assert got, lines[0]
    azimuth, elevation, z_m, true_m = (float(g) for g in got.groups())
    assert azimuth - 17 > 0.5 and elevation == 0.0 and z_m == pytest.approx(true_m, rel=0.01)
    assert lines[1].startswith("not azimuth 17, elevation 0 as asked: the head aimed the right "
                               "camera there"), lines[1]
    why = re.search(r"from the middle of the baseline, (\d+) mm beside the right camera's line "
                    r"of sight: ([\d.]+) deg of parallax", lines[2])
    assert why, lines[2]
    beside_mm, parallax = float(why.group(1)), float(why.group(2))
    assert beside_mm == pytest.approx(head_model("kiel").geometry.baseline_mm / 2, abs=2)
    assert parallax == pytest.approx(azimuth - 17, abs=0.02)


def test_fixate_json_is_the_reply_with_the_documented_depth_point(endpoint):
    reply = json.loads("\n".join(client_run(endpoint, "fixate", "-5", "0", "--json")))
    assert set(reply) == {"schema", "t", "t_mono", "command", "ok", "point"}
    assert shape(reply["point"]) == shape(documented("headd/depth-point/1"))


# ---- move, home, stop -----------------------------------------------------------------------
def test_move_home_and_stop_each_say_what_was_done_in_a_line(endpoint):
    assert client_run(endpoint, "move", "pan=10", "tilt=-5") == [
        "moved: pan 10.000, tilt -5.000 deg"]
    axes = call(endpoint, "status")["axes"]
    assert axes["pan"]["position_deg"] == pytest.approx(10, abs=0.001)
    assert axes["tilt"]["position_deg"] == pytest.approx(-5, abs=0.001)
    started = client_run(endpoint, "move", "pan=4", "--no-wait")
    assert len(started) == 1 and re.match(r"move job \d+ started: pan to 4\.000 deg", started[0])
    homed = client_run(endpoint, "home")
    axes = call(endpoint, "status")["axes"]
    assert homed == ["homed: " + ", ".join(f"{n} {axes[n]['position_deg']:.3f}" for n in AXES)
                     + " deg"]
    assert client_run(endpoint, "stop") == ["stopped (was idle)"]


def test_move_json_is_the_reply(endpoint):
    reply = json.loads("\n".join(client_run(endpoint, "move", "pan=2", "--json")))
    assert set(reply) == {"schema", "t", "t_mono", "command", "ok", "axes"}
    assert set(reply["axes"]) == {"pan"}
    assert shape(reply["axes"]["pan"]) == shape(documented("headd/state/1")["axes"]["pan"])
    stop = json.loads("\n".join(client_run(endpoint, "stop", "--json")))
    assert shape(stop) == shape(documented("headd/reply/1 (the reply to `cmd/stop`)"))


# ---- watch ----------------------------------------------------------------------------------
def test_watch_shows_each_kind_in_a_whole_line(endpoint):
    """A state line names all four axes (on main it was cut after pan), and each kind a
    fixation publishes has its line."""
    watch = subprocess.Popen([sys.executable, "-m", "headd", "watch", "--seconds", "8",
                              "--head", HEAD, "--connect", endpoint], cwd=ROOT,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(2.0)                              # subscribed before the fixation starts
    client_run(endpoint, "fixate", "-12", "0")
    out, err = watch.communicate(timeout=60)
    assert watch.returncode == 0 and err == "", err
    lines = out.splitlines()
    by_kind: dict[str, list[str]] = {}
    for line in lines:
        by_kind.setdefault(line.split()[1], []).append(line)
    assert {"state", "vergence", "depth/point", "depth/map", "camera/left",
            "camera/right"} <= set(by_kind), sorted(by_kind)
    number = r"-?\d+\.\d{3}( \([^)]*\))?"
    state = re.compile(rf"\d\d:\d\d:\d\d state \w+: pan {number}, tilt {number}, "
                       rf"left_vergence {number}, right_vergence {number} deg; skew [\d.]+ s")
    assert all(state.fullmatch(line) for line in by_kind["state"]), by_kind["state"][:3]
    assert any(re.search(r"azimuth -1[01]\.\d\d, elevation 0\.00 deg, Z \d+\.\d{3} m", line)
               for line in by_kind["depth/point"]), by_kind["depth/point"]
    assert all(line.endswith(" deg") and "image/jpeg 512x480" in line
               for line in by_kind["camera/left"]), by_kind["camera/left"][:2]
    assert all(re.search(r"converged; at pan .* right_vergence -?\d+\.\d{3} deg$", line)
               for line in by_kind["vergence"]), by_kind["vergence"][:2]


def test_watch_rate_prints_each_keys_messages_and_bytes_a_second(endpoint):
    lines = client_run(endpoint, "watch", "--rate", "--count", "3", "--interval", "1")
    tables = [i for i, line in enumerate(lines) if "msgs/s" in line and "bytes/s" in line]
    assert len(tables) == 3, lines
    last = {line.split()[0]: line.split() for line in lines[tables[-1] + 1:]}
    assert {"state", "camera/left", "camera/right"} <= set(last), lines
    rate, bytes_s = float(last["state"][1]), last["state"][2:4]
    assert rate > 0 and bytes_s[1].endswith("/s"), last["state"]
    reports = [json.loads(line) for line in client_run(
        endpoint, "watch", "--rate", "--json", "--count", "2", "--interval", "1")]
    assert len(reports) == 2
    state = reports[-1]["keys"][f"headd/{HEAD}/state"]
    assert state["messages_s"] > 0 and state["bytes_s"] > 0 and state["messages"] >= 2
    # bytes/s over the window are its messages' sizes at about its rate
    assert state["bytes_s"] == pytest.approx(state["messages_s"] * state["mean_bytes"], rel=0.5)


def test_the_rate_meter_counts_as_ros2_topic_hz_and_bw():
    from headd.cli.watch import RateMeter

    meter = RateMeter(window_s=5.0)
    for i in range(11):                          # 10 Hz for 1 s, 100 bytes each
        meter.add("a", 100, 10.0 + 0.1 * i)
    meter.add("b", 7, 10.5)
    report = meter.report(now=11.0)
    assert report["a"] == {"messages_s": 10.0, "bytes_s": 1100.0, "mean_bytes": 100.0,
                           "messages": 11, "bytes": 1100}
    assert report["b"]["messages_s"] is None and report["b"]["bytes_s"] == 14.0
    later = meter.report(now=20.0)               # both silent for longer than the window
    assert later["a"]["messages_s"] == 0.0 and later["a"]["bytes_s"] == 0.0
    assert later["a"]["messages"] == 11


# ---- explore --------------------------------------------------------------------------------
def test_explore_on_the_daemon_prints_json_with_json(endpoint, tmp_path):
    reply = json.loads("\n".join(client_run(endpoint, "explore", "--azimuth", "-8:8",
                                            "--json", "--out", str(tmp_path), timeout=240,
                                            progress=True)))
    assert reply["status"] == "done" and reply["points"], reply
    assert set(reply) == {"job", "status", "outcome", "points", "plot"}
    assert reply["plot"] == str(tmp_path / "explore.png")
    assert set(reply["points"][0]) == set(documented("headd/depth-point/1"))


@pytest.mark.parametrize("config", [None, "configs/bisight.toml", "configs/humanoid"])
def test_the_right_line_of_sight_is_the_right_cameras_axis_of_the_kinematics(config):
    """The line of sight fixate's words reckon from a reply's joints is the right
    camera's optical axis as headd.drivers.kinematics has it, for a head with pan and
    tilt (kiel, the humanoid one with its optical offset) and for one on its fixed mount."""
    import random

    from headd.bus.replies import right_line_of_sight
    from headd.config import load_config
    from headd.drivers.kinematics import camera_poses, direction_angles
    from headd.drivers.model import HUMANOID

    model = HUMANOID if config == "configs/humanoid" else load_config(
        None if config is None else f"{ROOT}/{config}").model
    rng = random.Random(3)
    for _ in range(20):
        joints = {n: rng.uniform(a.min_deg, a.max_deg) for n, a in model.axes.items()}
        _, right = camera_poses(model, joints)
        assert right_line_of_sight(joints) == pytest.approx(direction_angles(right.axis),
                                                             abs=1e-9)


def test_explore_on_the_daemon_prints_at_most_25_lines_saying_what_it_left_out(endpoint,
                                                                                 tmp_path):
    """The whole default region (azimuth -55..50) measures more points than 25 lines
    hold: the table shows 21, spread over the azimuth, says how many there are, and where
    the polar depth plot of all of them is."""
    lines = client_run(endpoint, "explore", "--out", str(tmp_path), timeout=240,
                       progress=True)
    assert len(lines) <= MOST_LINES, lines
    assert lines[-1] == f"polar plot: {tmp_path / 'explore.png'}"
    explored = re.match(r"explored: (\d+) points in \d+ views", lines[-2])
    assert explored, lines[-2]
    total = int(explored.group(1))
    rows = [float(line.split()[0]) for line in lines[1:-3]]
    assert total > len(rows) == 21 and rows == sorted(rows), lines
    assert lines[-3] == f"(21 of the {total} points, evenly over the azimuth; all of them: --json)"


def test_status_names_the_controls_a_camera_kept_otherwise():
    """docs/messages.md's status of V4L2 cameras (which clamped a gain): the cameras' line
    names each control kept otherwise than asked, and only those."""
    from headd.bus.replies import status_lines

    lines = status_lines(documented("headd/reply/1 (the reply to `cmd/status`)"))
    cameras = next(line for line in lines if line.startswith("cameras: v4l2, 2412 pairs"))
    assert cameras.endswith("; not as asked: left gain 255 (asked 400), right gain 32 "
                            "(asked 400)"), cameras
    assert lines[0].startswith("head sim: exploring, ") and "explore job 1" in lines[1]
    assert len(lines) <= MOST_LINES


def test_watch_says_an_axis_trouble_and_a_points_depth_as_status_and_fixate_do():
    """One wording of what is wrong with an axis and of a depth, whichever command says it."""
    from headd.bus.replies import axis_trouble, depth_words
    from headd.cli.watch import point_line, state_line

    pan = {"position_deg": 1.0, "velocity_deg_s": 0.0, "homed": False, "enabled": True,
           "limit": "max", "fault": True, "fault_reason": "following error"}
    tilt = {"position_deg": -2.0, "velocity_deg_s": 12.0, "homed": True, "enabled": True,
            "limit": None, "fault": False, "fault_reason": None}
    line = state_line({"mode": "fault", "axes": {"pan": pan, "tilt": tilt}})
    assert axis_trouble(pan) == "fault: following error, max limit switch, not homed"
    assert f"pan 1.000 ({axis_trouble(pan)})" in line and "tilt -2.000 (+12.0 deg/s)" in line
    point = {"job": 3, "azimuth_deg": 10.0, "elevation_deg": 1.0, "z_mm": 3804.0,
             "z_true_mm": 3805.0, "fused": {"z_mm": 3803.0, "sigma_mm": 2.0}, "cycles": 6,
             "residual_px": 0.1}
    assert depth_words(point) == "Z 3.804 m (fused 3.803 ± 0.002 m, true 3.805 m)"
    assert point_line(point) == ("job 3: azimuth 10.00, elevation 1.00 deg, Z 3.804 m (fused "
                                 "3.803 ± 0.002 m, true 3.805 m); 6 cycles, residual +0.10 px")
