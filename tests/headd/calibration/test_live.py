"""Calibrating from live cameras: the config's simulated cameras, a board that moves
between grabs; a view is kept when the board is whole in one image or both, sharp and
somewhere new for a camera that sees it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from headd.assembly import assemble
from headd.calibration import live
from headd.calibration.board import Board
from headd.calibration.errors import CalibrationError
from headd.calibration.live import collect
from headd.calibration.simulated import board_poses
from headd.calibration.solve import View, calibrate
from headd.config import parse_config
from headd.drivers.interface import StereoCamera, StereoFrame
from headd.drivers.model import KIEL
from headd.sim.scene import Chessboard, chessboard_scene
from tests.conftest import headd

BOARD = Board(9, 6, 25.0)


class MovingBoard(StereoCamera):
    """The config's simulated cameras, before which an operator holds the board at the
    next pose of ``script`` (pose, blur) at each grab."""

    backend_name = "sim"

    def __init__(self, cameras, script) -> None:
        self.cameras, self.script, self.grabs = cameras, list(script), 0
        # The simulator's knobs are set on it, not on the skew check make_cameras puts
        # around it (an attribute set on a wrapper stays on the wrapper).
        self.simulator = cameras.raw

    def open(self) -> None:
        self.cameras.open()

    def close(self) -> None:
        self.cameras.close()

    def grab(self) -> StereoFrame:
        (_, centre, rotation), blur = self.script[self.grabs % len(self.script)]
        self.grabs += 1
        self.simulator.show(chessboard_scene(Chessboard(9, 6, 25.0), centre, rotation))
        self.simulator.blur_sigma = blur
        # The operator holds the board still until the cameras show it there: the frames
        # in flight (exposed before it moved, delivered a frame or two later) are not it.
        shown_at = self.simulator.clock.monotonic()
        while (frame := self.cameras.grab()).t_left < shown_at:
            pass
        return frame


@pytest.fixture
def sim_cameras():
    """The config's raw simulated cameras, on the fast clock: a grab's wait for the next
    frame is leapt over."""
    head = assemble(parse_config({"sim": {"time": "fast"}}), calibrated=False)
    with head.open(cameras=False):
        yield head.cameras


def test_views_are_taken_when_sharp_new_and_whole_in_one_or_both(sim_cameras):
    poses = board_poses(BOARD, KIEL)
    pair = [p for p in poses if p[0].startswith("both")]
    one_side = next(p for p in poses if p[0] == "left0000")      # out of the right image
    nowhere = ("nowhere", np.array([0.0, 0.0, -1000.0]), np.eye(3))   # behind the head
    script = [(pair[0], 0.0), (pair[0], 0.0), (pair[1], 2.0), (one_side, 0.0),
              (one_side, 0.0), (nowhere, 0.0), *((p, 0.0) for p in pair[1:4])]
    said: list[str] = []
    with MovingBoard(sim_cameras, script) as camera:
        views, size = collect(camera, BOARD, said.append, views=5, seconds=60)
    assert size == (512, 480) and len(views) == 5
    # 4 refused: the same place twice (both, then one side), blurred, no board.
    assert camera.grabs == 9
    assert any("too like view 01" in s for s in said)
    assert any("too like view 02" in s for s in said)
    assert any(s.startswith("blurred (edges") for s in said)
    assert any("not seen whole in either image" in s for s in said)
    one = views[1]                               # the left camera's alone
    assert one.left is not None and one.right is None
    assert [v.both for v in views] == [True, False, True, True, True]
    taken = [s for s in said if " taken; " in s]
    assert len(taken) == 5 and taken[-1].startswith(
        "view 05 taken; views 5/5 (left 5, right 4, both 4); coverage left")
    assert "cells" in taken[-1]
    cal = calibrate(views, BOARD, size)
    assert cal.left.views == 5 and cal.right.views == 4 and cal.stereo.views == 4
    assert cal.stereo.baseline_mm == pytest.approx(250.0, abs=3.0)


def test_a_view_new_to_one_camera_keeps_only_that_cameras_corners(monkeypatch):
    # A rigid board cannot be new to one camera and old to the other in the simulator's
    # views; the collector's rule is checked on corners given to it.
    corners = BOARD.object_points()[:, :2].astype(float) + 100.0
    found = iter([(corners, corners + 200.0), (corners + 50.0, corners + 200.0),
                  (corners + 50.0, corners + 201.0)])
    monkeypatch.setattr(live, "view_of", lambda name, *_: View(name, *next(found)))
    monkeypatch.setattr(live, "edge_width", lambda *_: 2.5)
    collector = live.Collector(BOARD, (512, 480))
    image = np.zeros((480, 512), np.uint8)
    first, _ = collector.offer(image, image)
    second, _ = collector.offer(image, image)
    third, reason = collector.offer(image, image)
    assert first is not None and first.both
    assert second is not None and second.right is None
    assert np.array_equal(second.left, corners + 50.0)
    assert third is None and reason == "too like view 02"
    assert collector.status(5).startswith("views 2/5 (left 2, right 1, both 1)")


def test_too_few_views_when_stopped(sim_cameras):
    pair = [p for p in board_poses(BOARD, KIEL) if p[0].startswith("both")]
    ticks = iter(range(100))
    with MovingBoard(sim_cameras, [(pair[0], 0.0), (pair[1], 0.0)]) as camera, \
            pytest.raises(CalibrationError, match="2 views taken .* need at least 3"):
        collect(camera, BOARD, lambda _: None, views=10, seconds=5,
                clock=lambda: float(next(ticks)))


def test_the_command_on_live_cameras_that_never_see_a_board(tmp_path):
    out = tmp_path / "cal.toml"
    result = headd("calibrate", "cameras", "--seconds", "1", "--out", str(out), timeout=60)
    assert result.returncode == 2, result.stderr
    assert "grabbing from the sim cameras" in result.stderr
    last = result.stderr.strip().splitlines()[-1]
    assert last == ("headd calibrate cameras: 0 views taken of the board of 9x6 inner corners, "
                    "squares of 25 mm: need at least 3")
    assert not out.exists() and result.stdout == ""
    json.dumps(result.stderr)


def test_ctrl_c_calibrates_from_the_views_taken(sim_cameras):
    pair = [p for p in board_poses(BOARD, KIEL) if p[0].startswith("both")]

    class Interrupted(MovingBoard):
        def grab(self) -> StereoFrame:
            if self.grabs == 4:
                raise KeyboardInterrupt
            return super().grab()

    said: list[str] = []
    with Interrupted(sim_cameras, [(p, 0.0) for p in pair]) as camera:
        views, _ = collect(camera, BOARD, said.append, views=20, seconds=60)
    assert len(views) == 4 and said[-1] == "stopped (Ctrl-C)"
