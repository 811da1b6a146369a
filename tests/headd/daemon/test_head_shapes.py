"""Heads with fewer axes (issue 19, Done-when 1 and 2): a UniSight pan/tilt base alone and a
BiSight vergence head on a fixed mount, each run by ``headd run --config configs/...`` on
the simulator, serving state, move, home, stop and status; the UniSight's fixate aims, the
BiSight's verges and measures; whatever needs an absent axis or camera is refused naming
it, with nothing moved. And the simulated controller of such a head has only its motors."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Iterator

import cv2
import numpy as np
import pytest
import serial

from headd.bus import BusError, Client
from headd.bus.messages import CommandError
from headd.config import ConfigError, load_config, parse_config
from headd.drivers.clock import WALL_CLOCK
from headd.drivers.kinematics import camera_poses, direction_angles
from headd.drivers.trc import TrcController
from headd.sim.mechanics import SimHead
from headd.sim.pmac_server import PmacServer
from tests.conftest import ROOT, free_port, headd, raw_reply


class RunningDaemon:
    """``headd run --config CONFIG`` in a process of its own, and a client of it."""

    def __init__(self, config: str) -> None:
        self.head = load_config(f"{ROOT}/{config}").head.name
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.process = subprocess.Popen(
            [sys.executable, "-m", "headd", "run", "--config", config, "--listen",
             self.endpoint], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            text=True)
        deadline = time.monotonic() + 60
        while True:                       # until the daemon listens
            try:
                self.client = Client(self.head, self.endpoint)
                break
            except BusError:
                assert self.process.poll() is None, self.process.communicate()
                assert time.monotonic() < deadline, "the daemon did not listen"
        while self._status().get("mode") != "idle":
            assert self.process.poll() is None, self.process.communicate()
            assert time.monotonic() < deadline, "the daemon did not become idle"
            time.sleep(0.2)

    def _status(self) -> dict:
        try:
            return self.client.call("status", timeout_s=2)
        except (CommandError, TimeoutError):
            return {}

    def call(self, command: str, payload: dict | None = None) -> dict:
        return self.client.call(command, payload or {}, timeout_s=60)

    def positions(self) -> dict[str, float]:
        return {n: a["position_deg"] for n, a in self.call("status")["axes"].items()}

    def refused(self, command: str, payload: dict) -> str:
        """The refusal's words; the axes are where they were."""
        before = self.positions()
        with pytest.raises(CommandError) as refusal:
            self.call(command, payload)
        assert self.positions() == pytest.approx(before, abs=1e-6)
        return str(refusal.value)

    def close(self) -> None:
        self.client.close()
        self.process.terminate()
        self.process.communicate(timeout=20)
        assert self.process.returncode == 0


@pytest.fixture(scope="module")
def unisight() -> Iterator[RunningDaemon]:
    daemon = RunningDaemon("configs/unisight.toml")
    yield daemon
    daemon.close()


@pytest.fixture(scope="module")
def bisight() -> Iterator[RunningDaemon]:
    daemon = RunningDaemon("configs/bisight.toml")
    yield daemon
    daemon.close()


def test_the_unisight_serves_its_two_axes_and_aims(unisight):
    status = unisight.call("status")
    assert set(status["axes"]) == {"pan", "tilt"} and status["mode"] == "idle"
    moved = unisight.call("move", {"axes": {"pan": 20.0, "tilt": -5.0}})
    assert moved["axes"]["pan"]["position_deg"] == pytest.approx(20.0, abs=0.05)
    moved = unisight.call("move", {"axes": {"tilt": 3.0}, "relative": True})
    assert moved["axes"]["tilt"]["position_deg"] == pytest.approx(-2.0, abs=0.05)
    # A monocular fixate: the head turned to the direction, no depth.
    aimed = unisight.call("fixate", {"azimuth_deg": -12.0, "elevation_deg": 7.5})
    assert "point" not in aimed
    assert aimed["aimed"] == {"azimuth_deg": -12.0, "elevation_deg": 7.5}
    assert aimed["axes"]["pan"]["position_deg"] == pytest.approx(-12.0, abs=0.05)
    assert aimed["axes"]["tilt"]["position_deg"] == pytest.approx(7.5, abs=0.05)
    homed = unisight.call("home")
    assert set(homed["axes"]) == {"pan", "tilt"}
    assert unisight.call("stop")["stopped"]
    # The state on the bus has the two axes.
    samples: list[dict] = []
    sub = unisight.client.subscribe(f"headd/{unisight.head}/state",
                                    lambda key, sample: samples.append(sample))
    deadline = time.monotonic() + 10
    while not samples and time.monotonic() < deadline:
        time.sleep(0.05)
    sub.undeclare()
    assert samples and set(samples[-1]["axes"]) == {"pan", "tilt"}


def test_the_unisights_one_camera_is_published_and_aimed(unisight):
    """Its one camera's JPEG on camera/right (none on camera/left), with the joints of the
    frame; a fixate turns it to look along the direction."""
    images: dict[str, list] = {"left": [], "right": []}

    def got(sample) -> None:
        side = str(sample.key_expr).rsplit("/", 1)[1]
        meta = json.loads(sample.attachment.to_bytes())
        images[side].append((sample.payload.to_bytes(), meta))

    sub = unisight.client.session.declare_subscriber(f"headd/{unisight.head}/camera/*", got)
    aimed = unisight.call("fixate", {"azimuth_deg": 8.0, "elevation_deg": -4.0})
    images["right"].clear()                 # those of the head on its way there
    deadline = time.monotonic() + 10
    while len(images["right"]) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    sub.undeclare()
    assert len(images["right"]) >= 2 and images["left"] == []
    jpeg, meta = images["right"][-1]
    image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_UNCHANGED)
    assert image.shape[:2] == (480, 512) and meta["side"] == "right"
    assert meta["joints_deg"]["pan"] == pytest.approx(8.0, abs=0.05)
    model = load_config(f"{ROOT}/configs/unisight.toml").model
    _, right = camera_poses(model, {n: a["position_deg"] for n, a in aimed["axes"].items()})
    assert direction_angles(right.axis) == pytest.approx((8.0, -4.0), abs=0.05)


@pytest.mark.parametrize(("command", "payload", "words"), [
    ("move", {"axes": {"left_vergence": 2.0}}, "has no left_vergence axis"),
    ("move", {"axes": {"pan": 2.0, "right_vergence": 1.0}}, "has no right_vergence axis"),
    ("move", {"axes": {"pan": 91.0}}, "move: pan 91 deg is outside its soft limits [-90, 90] deg"),
    ("move", {"axes": {"tilt": 50.0}, "relative": True}, "outside its soft limits"),
    ("move", {"axes": {"roll": 1.0}}, "unknown axis 'roll'"),
    ("move", {"axes": []}, "axes must be an object"),
    ("explore", {}, "has no left_vergence, right_vergence"),
    ("fixate", {"azimuth_deg": 95.0, "elevation_deg": 0.0}, "pan soft limits [-90, 90]"),
    ("fixate", {"azimuth_deg": 0.0, "elevation_deg": 60.0},
     "fixate: elevation: tilt 60 deg is outside its soft limits [-30, 45] deg"),
])
def test_the_unisight_refuses_naming_what_is_missing(unisight, command, payload, words):
    assert words in unisight.refused(command, payload)


def test_the_bisight_verges_on_a_level_direction_and_measures_it(bisight):
    status = bisight.call("status")
    assert set(status["axes"]) == {"left_vergence", "right_vergence"}
    point = bisight.call("fixate", {"azimuth_deg": 5.0, "elevation_deg": 0.0})["point"]
    assert set(point["joints_deg"]) == {"left_vergence", "right_vergence"}
    assert point["elevation_deg"] == pytest.approx(0.0, abs=0.05)
    # The simulator's truth rides along in the sample (never read by the daemon itself).
    assert point["z_mm"] == pytest.approx(point["z_true_mm"], rel=0.01)
    # The right camera looks where it was asked, from its fixed mount.
    model = load_config(f"{ROOT}/configs/bisight.toml").model
    _, right = camera_poses(model, point["joints_deg"])
    assert direction_angles(right.axis)[0] == pytest.approx(5.0, abs=0.05)
    moved = bisight.call("move", {"axes": {"left_vergence": 3.0, "right_vergence": 2.0}})
    assert moved["axes"]["right_vergence"]["position_deg"] == pytest.approx(2.0, abs=0.05)


@pytest.mark.parametrize(("command", "payload", "words"), [
    ("fixate", {"azimuth_deg": 5.0, "elevation_deg": 3.0}, "needs the tilt axis"),
    ("fixate", {"azimuth_deg": 45.0, "elevation_deg": 0.0}, "no pan on this bisight head"),
    ("explore", {}, "has no pan, tilt"),
    ("move", {"axes": {"pan": 1.0}}, "has no pan axis"),
    ("move", {"axes": {"right_vergence": -11.0}},
     "move: right_vergence -11 deg is outside its soft limits [-10, 40] deg"),
    ("move", {"axes": {"left_vergence": "far"}}, "must be a number, not \"far\""),
])
def test_the_bisight_refuses_naming_what_is_missing(bisight, command, payload, words):
    assert words in bisight.refused(command, payload)


def test_a_shape_is_checked_against_its_axes_and_cameras():
    with pytest.raises(ConfigError, match=r"\[axes.pan\] is given, but a bisight head has no pan"):
        parse_config({"head": {"shape": "bisight"}, "axes": {"pan": {"motor": 1}}})
    # A UniSight carries one camera, the right.
    with pytest.raises(ConfigError, match="cameras.left = .*carries one camera"):
        parse_config({"head": {"shape": "unisight"}, "cameras": {"left": "/dev/video0"}})
    with pytest.raises(ConfigError, match="needs its one camera"):
        parse_config({"head": {"shape": "unisight"}, "motion": {"backend": "trc", "port": "x"},
                      "cameras": {"backend": "v4l2"}})
    one = parse_config({"head": {"shape": "unisight"}, "motion": {"backend": "trc", "port": "x"},
                        "cameras": {"backend": "v4l2", "right": "/dev/video0"}})
    assert one.model.camera_sides == ("right",)
    with pytest.raises(ConfigError, match="calibration.file .*one camera"):
        parse_config({"head": {"shape": "unisight"},
                      "calibration": {"file": "cal.toml"}})
    with pytest.raises(ConfigError, match="head.shape"):
        parse_config({"head": {"shape": "trisight"}})


def test_the_simulated_controller_of_a_unisight_has_only_its_motors(tmp_path):
    """The PMAC simulator built for a UniSight answers motors 1 and 2 and refuses 3; the
    trc driver runs the two axes over the pty."""
    model = load_config(f"{ROOT}/configs/unisight.toml").model
    server = PmacServer(SimHead(model, WALL_CLOCK), baudrate=115200,
                        link_path=str(tmp_path / "ttyTRC"))
    server.start()
    try:
        with serial.Serial(server.port, 115200, timeout=0.1) as line:
            assert raw_reply(line, b"#1P").endswith(b"\x06")
            assert b"\x07ERR" in raw_reply(line, b"#3P")
        trc = TrcController(model, port=server.port, baudrate=115200, timeout_s=0.3)
        with trc:
            trc.activate()
            trc.home()
            trc.wait_homed(timeout_s=20.0)
            trc.move({"pan": 4.0, "tilt": -1.5})
            states = trc.wait_in_position(timeout_s=10.0)
            assert set(states) == {"pan", "tilt"}
            assert states["pan"].position_deg == pytest.approx(4.0, abs=0.01)
    finally:
        server.stop()


def test_headd_move_on_the_command_line_works_on_a_bisight(bisight):
    out = subprocess.run([sys.executable, "-m", "headd", "move", "--json", "--head", bisight.head,
                          "--connect", bisight.endpoint, "left_vergence=1.5",
                          "right_vergence=1.5"], capture_output=True, text=True, timeout=60,
                         cwd=ROOT)
    assert out.returncode == 0, out.stderr
    reply = json.loads(out.stdout)
    assert reply["axes"]["left_vergence"]["position_deg"] == pytest.approx(1.5, abs=0.05)


@pytest.mark.parametrize(("args", "words"), [
    (("cameras", "--config", "configs/unisight.toml", "--unit", "1"),
     "a unisight head has one camera, and the camera calibration is of a pair"),
    (("head", "--config", "configs/bisight.toml", "--calibration", "cal.toml"),
     "a bisight head has no pan, tilt, and the head's calibration fits"),
    (("check", "--config", "configs/unisight.toml", "--calibration", "cal.toml"),
     "a unisight head has no left_vergence, right_vergence"),
])
def test_a_calibration_of_what_the_head_has_not_is_refused_in_one_line(args, words):
    result = headd("calibrate", *args)
    assert result.returncode == 2 and result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], result.stderr


def test_the_command_line_says_what_a_unisight_aimed_at_and_a_bisights_axes(unisight,
                                                                              bisight):
    """In words (docs/cli.md): a UniSight aims, with no depth; a BiSight's status has a
    row for each of its two axes, none for what it has not."""
    out = subprocess.run([sys.executable, "-m", "headd", "fixate", "--head", unisight.head,
                          "--connect", unisight.endpoint, "--", "-12", "7.5"],
                         capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    axes = unisight.call("status")["axes"]
    assert out.stdout.splitlines() == [
        f"aimed at azimuth -12, elevation 7.5 deg: pan {axes['pan']['position_deg']:.3f}, "
        f"tilt {axes['tilt']['position_deg']:.3f} deg (this head has no vergence: no depth)"]
    out = subprocess.run([sys.executable, "-m", "headd", "status", "--head", bisight.head,
                          "--connect", bisight.endpoint], capture_output=True, text=True,
                         timeout=60, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    rows = [line.split()[0] for line in out.stdout.splitlines()
            if line.split()[0] in ("pan", "tilt", "left_vergence", "right_vergence")]
    assert rows == ["left_vergence", "right_vergence"], out.stdout
