"""``headd calibrate head`` and ``check`` on the config's own head, a separate process
driving the real trc driver over the pty simulator's line: a SIGINT, SIGTERM or SIGHUP
while the axes move leaves them stopped, said, with exit code 128 + the signal; and a
pose beyond a soft limit is refused before anything moves (the head not even homed); and
in the driver itself, the stop after a request a signal cut short reads its own reply."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from headd.calibration.board import Board
from headd.calibration.file import write_calibration
from headd.calibration.head import POSES
from headd.calibration.headfit import PARAMETERS, HeadFit
from headd.calibration.solve import Calibration, CameraFit, StereoFit
from headd.drivers.clock import WALL_CLOCK
from headd.drivers.kinematics import Kinematics
from headd.drivers.model import AXIS_NAMES, KIEL
from headd.sim.mechanics import SimHead
from tests.conftest import ROOT, default_sigint, headd

PAN_SPEED_DEG_S = 5.0            # homing from pan 40 deg: 8 s, the signal comes in its first


@pytest.fixture
def sim_head() -> SimHead:
    """The pty simulator's head (tests/conftest.py's pmac_server serves it), powered up
    with pan 40 deg from its home switch, so that homing moves it for seconds."""
    return SimHead(KIEL, WALL_CLOCK, power_on_deg={"pan": 40.0, "tilt": -2.0,
                                                   "left_vergence": 1.5,
                                                   "right_vergence": -1.0})


def config_on(tmp_path: Path, port: str, extra: str = "") -> Path:
    """The Kiel head on the simulator's pty, its pan slowed; cameras that are not there
    (a calibration opens them only once the axes are homed)."""
    config = tmp_path / "head.toml"
    config.write_text(f'[head]\nname = "lab"\nmodel = "kiel"\n'
                      f'[motion]\nbackend = "trc"\nport = "{port}"\nbaudrate = 115200\n'
                      f'[cameras]\nbackend = "v4l2"\nleft = "{tmp_path}/no-left"\n'
                      f'right = "{tmp_path}/no-right"\n'
                      f'[axes.pan]\nmotor = 1\nspeed_deg_s = {PAN_SPEED_DEG_S}\n{extra}')
    return config


def calibration_file(tmp_path: Path) -> Path:
    """A calibration of head "lab" (the Kiel model's nominal cameras, a head table at the
    nominal kinematics): what calibrate head and check read before they move."""
    cam = KIEL.camera
    f = cam.focal_px
    K = np.array([[f, 0, cam.width / 2], [0, f, cam.height / 2], [0, 0, 1]])
    fit = CameraFit(K, np.zeros(5), 0.1, 10)
    stereo = StereoFit(np.eye(3), np.array([-KIEL.geometry.baseline_mm, 0.0, 0.0]), 0.1, 10)
    head = HeadFit(Kinematics(dict.fromkeys(AXIS_NAMES, 0.0)), 0.05,
                   {name: 0.01 for name, _ in PARAMETERS}, KIEL.geometry.baseline_mm, 0.03,
                   24, 10, date="2026-01-01T00:00:00+00:00")
    cal = Calibration((cam.width, cam.height), Board(9, 6, 25.0), fit, fit, stereo, 10,
                      head="lab", model="kiel", date="2026-01-01T00:00:00+00:00",
                      kinematics=head)
    path = tmp_path / "cal.toml"
    write_calibration(path, cal)
    return path


def moving(head: SimHead) -> list[str]:
    with head.lock:
        head.update()
        return [a.spec.name for a in head.by_name.values() if a.moving or a.homing]


COMMANDS = {"head": ("calibrate", "head"), "check": ("calibrate", "check")}


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP],
                         ids=lambda s: signal.Signals(s).name)
@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_a_signal_while_the_axes_move_stops_them_and_says_so(command, sig, pmac_server,
                                                            sim_head, tmp_path):
    config = config_on(tmp_path, pmac_server.port)
    cal = calibration_file(tmp_path)
    proc = subprocess.Popen([sys.executable, "-m", "headd", *COMMANDS[command], "--config",
                             str(config), "--calibration", str(cal)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=default_sigint)
    try:
        deadline = time.monotonic() + 60
        while "pan" not in moving(sim_head):           # homing under way
            assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
            time.sleep(0.02)
        time.sleep(0.2)
        proc.send_signal(sig)
        sent = time.monotonic()
        code = proc.wait(timeout=30)
        _, stderr = proc.communicate()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    # The stop went out before the process ended: the pan axis decelerates over at most
    # its speed / acceleration (0.05 s here), well within the 1 s.
    while moving(sim_head) and time.monotonic() - sent < 1.0:
        time.sleep(0.01)
    assert moving(sim_head) == [], stderr
    pan = sim_head.by_name["pan"]
    assert not pan.homed and pan.actual / pan.spec.counts_per_deg > 5.0   # stopped midway
    name = signal.Signals(sig).name
    assert code == 128 + sig, stderr
    assert "stopped the axes" in stderr and name in stderr, stderr
    assert "Traceback" not in stderr, stderr


def poses_file(tmp_path: Path, extra: str) -> Path:
    path = tmp_path / "poses.txt"
    path.write_text("".join(" ".join(f"{p[a]:g}" for a in AXIS_NAMES) + "\n"
                            for p in POSES[:8]) + extra)
    return path


def test_calibrate_head_refuses_a_pose_beyond_a_limit_before_anything_moves(
        pmac_server, sim_head, tmp_path):
    """The ninth pose is beyond pan's limit: refused before the controller is even
    opened, not by the driver after homing and eight poses."""
    config = config_on(tmp_path, pmac_server.port)
    poses = poses_file(tmp_path, "95 0 2 2\n")
    result = headd("calibrate", "head", "--config", str(config), "--calibration",
                   str(calibration_file(tmp_path)), "--poses", str(poses), timeout=60)
    assert result.returncode == 2, result.stderr
    assert ("pose (95, 0, 2, 2): pan 95 deg is outside its soft limits [-90, 90] deg"
            in result.stderr)
    assert pmac_server.line_count == 0                 # not a line sent to the controller
    assert not any(a.homed for a in sim_head.by_name.values())


def test_calibrate_check_refuses_its_poses_beyond_a_limit_before_anything_moves(
        pmac_server, sim_head, tmp_path):
    """A head whose tilt stops at 5 deg: check's poses tilt to 9, refused before it homes."""
    config = config_on(tmp_path, pmac_server.port, "[axes.tilt]\nmotor = 2\nmax_deg = 5.0\n")
    result = headd("calibrate", "check", "--config", str(config), "--calibration",
                   str(calibration_file(tmp_path)), timeout=60)
    assert result.returncode == 2, result.stderr
    assert "tilt 9 deg is outside its soft limits [-45, 5] deg" in result.stderr
    assert pmac_server.line_count == 0
    assert not any(a.homed for a in sim_head.by_name.values())


def test_a_second_signal_does_not_cut_the_stop_short():
    """The first signal ends the command; one more while its finally blocks stop the axes
    is let by, and the handlers are the command's own: put back once it has ended."""
    from headd.cli.signals import Interrupted, stopping_on_signals

    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    stopped = []
    with pytest.raises(Interrupted) as caught, stopping_on_signals():
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(10)
        finally:
            os.kill(os.getpid(), signal.SIGHUP)        # while "stopping the axes"
            time.sleep(0.01)
            stopped.append(True)
    assert stopped == [True]
    assert caught.value.signum == signal.SIGTERM and caught.value.exit_code == 143
    assert {s: signal.getsignal(s) for s in before} == before


class Cut(Exception):
    """What a signal's handler raised in the middle of a request."""


def test_a_request_a_signal_cuts_short_leaves_no_reply_for_the_stop(sim_head, tmp_path):
    """At 9600 baud a state read's reply takes about 0.1 s on the line: a signal 30 ms in
    cuts the read short, and the stop sent next reads its own reply, not that one (it
    was a StaleReplyError), and stops the axes."""
    from headd.drivers.dialect import builtin_dialect
    from headd.drivers.trc import TrcController
    from headd.sim.pmac_server import PmacServer

    server = PmacServer(sim_head, baudrate=9600, link_path=str(tmp_path / "tty"),
                        dialect=builtin_dialect())
    server.start()
    trc = TrcController(KIEL, port=server.port, baudrate=9600, timeout_s=1.0)
    try:
        trc.open()
        trc.activate()
        trc.home()                                     # pan homes from 40 deg: for seconds
        assert "pan" in moving(sim_head)

        def cut(*_: object) -> None:
            raise Cut

        before = signal.signal(signal.SIGALRM, cut)
        try:
            signal.setitimer(signal.ITIMER_REAL, 0.03)
            with pytest.raises(Cut):
                trc.read_state()
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, before)
        trc.stop()
        deadline = time.monotonic() + 1.0
        while moving(sim_head) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert moving(sim_head) == []
        assert not sim_head.by_name["pan"].homed
    finally:
        trc.close()
        server.stop()


def test_a_signal_that_cuts_the_stop_itself_short_still_leaves_the_axes_stopped(
        sim_head, tmp_path):
    """The first signal may come while the stop is under way (an error ended the poses,
    the operator presses Ctrl-C): here during the stop's resync of a line a timeout left
    dirty, a drain of at least 42 ms at 9600 baud before the stop is sent. The close
    after it stops the axes all the same (the driver's close stops first), and the
    signal ends the command."""
    from headd.calibration.head import stop_and_close
    from headd.cli.signals import Interrupted, stopping_on_signals
    from headd.drivers.dialect import builtin_dialect
    from headd.drivers.errors import HeadTimeoutError
    from headd.drivers.trc import TrcController
    from headd.sim.pmac_server import PmacServer

    server = PmacServer(sim_head, baudrate=9600, link_path=str(tmp_path / "tty"),
                        dialect=builtin_dialect())
    server.start()
    trc = TrcController(KIEL, port=server.port, baudrate=9600, timeout_s=0.5, retries=0)
    before = signal.signal(signal.SIGALRM, lambda *_: signal.raise_signal(signal.SIGINT))
    try:
        trc.open()
        trc.activate()
        trc.set_speed({"pan": PAN_SPEED_DEG_S})
        trc.home()                                     # pan homes from 40 deg: 8 s
        server.faults.silent = True
        with pytest.raises(HeadTimeoutError):
            trc.read_state()                           # the line dirty: the stop resyncs
        server.faults.silent = False
        assert "pan" in moving(sim_head)
        with pytest.raises(Interrupted), stopping_on_signals():
            signal.setitimer(signal.ITIMER_REAL, 0.015)
            stop_and_close(trc, lambda _message: None, ended_early=False)
        deadline = time.monotonic() + 1.0
        while moving(sim_head) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert moving(sim_head) == []
        assert not sim_head.by_name["pan"].homed
        assert not trc.is_open
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, before)
        trc.close()
        server.stop()
