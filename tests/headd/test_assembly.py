"""The one assembly (headd/assembly.py): a config becomes a head, with the clock it asks
for, the cameras its file calibrates and, with a head calibration, the axes in true
angles; and it is the only place that makes the parts."""

from __future__ import annotations

import ast
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from headd.assembly import assemble, open_head
from headd.bus import Client
from headd.calibration.board import Board
from headd.calibration.camera import CalibratedStereoCamera
from headd.calibration.errors import CalibrationError
from headd.calibration.file import write_calibration
from headd.calibration.headfit import PARAMETERS, HeadFit
from headd.calibration.motion import TrueAngleMotion
from headd.calibration.solve import Calibration, CameraFit, StereoFit
from headd.config import ConfigError, parse_config
from headd.daemon.core import Daemon
from headd.drivers.clock import WALL_CLOCK, wall_time
from headd.drivers.kinematics import Kinematics
from headd.drivers.model import AXIS_NAMES, KIEL
from headd.sim.clock import FastClock
from headd.simrig import SimRig
from tests.conftest import ROOT, free_port

HEAD = "sim"                     # the built-in default's head.name
OFFSETS = {"pan": 1.5, "tilt": -0.5, "left_vergence": 0.25, "right_vergence": -0.75}


def head_calibration_file(tmp_path: Path) -> Path:
    """A calibration of the default head (head.name "sim", the Kiel model's nominal cameras) whose
    head calibration puts the encoders' zeros at OFFSETS."""
    cam = KIEL.camera
    f = cam.focal_px
    K = np.array([[f, 0, cam.width / 2], [0, f, cam.height / 2], [0, 0, 1]])
    fit = CameraFit(K, np.zeros(5), 0.1, 10)
    stereo = StereoFit(np.eye(3), np.array([-KIEL.geometry.baseline_mm, 0.0, 0.0]), 0.1, 10)
    head = HeadFit(Kinematics(dict(OFFSETS)), 0.05, {name: 0.01 for name, _ in PARAMETERS},
                   KIEL.geometry.baseline_mm, 0.03, 24, 10, date="2026-01-01T00:00:00+00:00")
    cal = Calibration((cam.width, cam.height), Board(9, 6, 25.0), fit, fit, stereo, 10,
                      head=HEAD, model="kiel", date="2026-01-01T00:00:00+00:00",
                      kinematics=head)
    path = tmp_path / "cal.toml"
    write_calibration(path, cal)
    return path


def test_the_default_config_is_the_simulated_head_on_the_wall_clock():
    head = assemble(parse_config({}))
    assert head.motion.backend_name == "sim" and head.cameras.backend_name == "sim"
    assert head.clock is WALL_CLOCK and head.motion.clock is WALL_CLOCK
    assert head.aiming is head.motion and head.model == KIEL
    assert head.truth is not None          # the simulator knows what a fixation centres
    assert head.cameras.threaded           # on the wall clock a camera runs free


def test_fast_time_puts_the_simulated_head_on_simulated_time():
    head = open_head(parse_config({"sim": {"time": "fast"}}))
    with head:
        assert isinstance(head.clock, FastClock) and head.motion.clock is head.clock
        assert head.cameras.clock is head.clock and not head.cameras.threaded
        head.motion.activate()
        head.motion.home()
        head.motion.wait_homed(timeout_s=60.0)
        start = head.clock.monotonic()
        head.motion.move({"pan": 20.0})
        head.motion.wait_in_position(["pan"], timeout_s=30.0)
        # The move took simulated time (20 deg at the pan's speed), most of it leapt
        # over: the only thread on the clock, its every wait leaps.
        took = head.clock.monotonic() - start
        assert took >= 20.0 / KIEL.axes["pan"].speed_deg_s
        assert head.clock.leapt_s > 0.5 * took
        assert head.motion.read_state()["pan"].position_deg == pytest.approx(20.0, abs=0.05)
        assert head.cameras.grab().left.shape == (KIEL.camera.height, KIEL.camera.width)
    assert not head.motion.is_open


def test_fast_time_is_refused_for_a_real_controller_naming_the_key():
    with pytest.raises(ConfigError, match=r'sim.time = "fast" runs the in-process '
                       r'simulator only; motion.backend = "trc" runs in real time') as err:
        parse_config({"sim": {"time": "fast"}, "motion": {"backend": "trc",
                                                          "port": "/dev/null"}})
    assert err.value.key == "sim.time"


def test_the_daemon_on_fast_time_leaps_over_a_moves_waits():
    """On [sim] time = "fast" the daemon's control thread waits on simulated time that
    leaps: a slow move's simulated seconds are leapt over, not waited; the move arrives
    where it would on the wall clock. (No wall-clock bound: what is checked is the
    clock's own account.)"""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    daemon = Daemon(parse_config({"sim": {"time": "fast"}, "cameras": {"backend": "none"},
                                  "daemon": {"explore_on_start": False},
                                  "zenoh": {"listen": [endpoint]}}))
    assert isinstance(daemon.clock, FastClock)
    thread = threading.Thread(target=daemon.run, daemon=True)
    thread.start()
    client = Client("sim", endpoint)
    try:
        assert daemon.ready.wait(timeout=60), daemon.error
        assert daemon.motion.clock is daemon.clock
        before = daemon.clock.leapt_s
        # 30 deg at a tenth of the pan's speed: 10 s of simulated motion.
        speed = 0.1 * KIEL.axes["pan"].speed_deg_s
        reply = client.call("move", {"axes": {"pan": 30.0}, "speed": 0.1},
                            timeout_s=120)
        assert reply["axes"]["pan"]["position_deg"] == pytest.approx(30.0, abs=0.05)
        leapt = daemon.clock.leapt_s - before
        assert leapt > 0.5 * 30.0 / speed
    finally:
        client.close()
        daemon.shutdown()
        thread.join(timeout=10)
    assert not thread.is_alive() and daemon.error is None


def test_a_head_calibration_puts_the_aiming_axes_in_true_angles(tmp_path):
    path = head_calibration_file(tmp_path)
    config = parse_config({"calibration": {"file": str(path)}, "sim": {"time": "fast"}})
    with open_head(config) as head:
        assert isinstance(head.cameras, CalibratedStereoCamera)
        assert isinstance(head.aiming, TrueAngleMotion)
        head.motion.activate()
        head.motion.home()
        head.motion.wait_homed(timeout_s=60.0)
        readings = {n: s.position_deg for n, s in head.motion.read_state().items()}
        true = {n: s.position_deg for n, s in head.aiming.read_state().items()}
        alone = head.aiming.read_positions(AXIS_NAMES)      # a vergence cycle's read
        for name in AXIS_NAMES:
            assert true[name] == pytest.approx(readings[name] - OFFSETS[name])
            assert alone[name] == pytest.approx(true[name])
            # The soft limits the explorer plans within moved with the zeros.
            assert head.model.axes[name].max_deg == pytest.approx(
                KIEL.axes[name].max_deg - OFFSETS[name])
    raw = assemble(config, calibrated=False)
    assert raw.aiming is raw.motion and not isinstance(raw.cameras, CalibratedStereoCamera)


def test_a_rig_applies_its_calibration_through_the_assembly(tmp_path):
    path = head_calibration_file(tmp_path)
    with SimRig.build("plane", KIEL, calibration=str(path)) as rig:
        assert isinstance(rig.assembled.aiming, TrueAngleMotion)
        assert rig.assembled.aiming.raw is rig.motion and rig.assembled.clock is rig.clock
    with SimRig.build("plane", KIEL) as rig:
        assert rig.assembled.aiming is rig.motion
    other = replace(KIEL, name="humanoid")
    with pytest.raises(CalibrationError, match="is of head model 'kiel', this is head model "
                       "'humanoid'"):
        SimRig.build("plane", other, calibration=str(path))


# The functions that make a head's parts; only the assembly (and the table that defines
# them) may call them.
MAKERS = {"make_motion", "make_cameras", "with_kinematics"}
ALLOWED = {"headd/assembly.py", "headd/backends.py", "headd/calibration/motion.py"}


def test_the_head_is_assembled_in_one_place():
    callers = []
    for folder in ("headd", "drivers", "sim"):
        for path in sorted((Path(ROOT) / folder).rglob("*.py")):
            rel = path.relative_to(Path(ROOT)).as_posix()
            if rel in ALLOWED:
                continue
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Call):
                    name = getattr(node.func, "id", getattr(node.func, "attr", None))
                    if name in MAKERS:
                        callers.append(f"{rel}:{node.lineno} {name}")
    assert callers == []


def test_a_time_of_the_fast_clock_is_stamped_as_the_wall_clocks_now():
    """The daemon stamps a frame's exposure in wall-clock time through the head's clock:
    100 s leapt over on the fast clock are not 100 s into the future."""
    clock = FastClock()
    clock.sleep(100.0)                     # alone on the clock: leapt at once
    assert clock.leapt_s == pytest.approx(100.0, abs=0.01)
    now = time.time()
    assert abs(wall_time(clock.monotonic(), clock) - now) < 0.5
    assert wall_time(clock.monotonic()) - now > 99.0      # read as the machine's own
