"""A simulated unit (sim/unit.py): its truth, as `headd sim truth` prints it, and images
that differ from the ideal head's in each way a real unit's do."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from headd.cli.sim import unit_truth
from headd.drivers.clock import WALL_CLOCK
from headd.drivers.model import KIEL
from headd.drivers.trc import TrcController
from headd.sim.backend import SimController, SimStereoCamera
from headd.sim.clock import SimClock
from headd.sim.mechanics import SimHead
from headd.sim.pmac_server import PmacServer
from headd.sim.scene import Scene, Surface, build_scene
from tests.conftest import headd

REST = {"pan": 0.0, "tilt": 0.0, "left_vergence": 0.0, "right_vergence": 0.0}


def camera(unit: int, scene: Scene, fps: float | None = None,
           clock: SimClock | None = None) -> SimStereoCamera:
    clock = clock or SimClock()
    cams = SimStereoCamera(KIEL, SimHead(KIEL, clock, unit=unit), scene, clock=clock, fps=fps)
    cams.open()
    return cams


def edge_scene(x_mm: float = 450.0, distance_mm: float = 2000.0) -> Scene:
    """A plane, dark left of x = ``x_mm`` and bright right of it: one straight vertical
    edge, well off the image centre (where radial distortion bends lines most)."""
    half = 3000.0
    texel = 2.0
    cols = int(2 * half / texel)
    texture = np.full((cols, cols), 40, np.uint8)
    texture[:, int((x_mm + half) / texel):] = 220
    wall = Surface("edge", np.array([-half, half, distance_mm]), np.array([1.0, 0, 0]),
                   np.array([0, -1.0, 0]), 2 * half, 2 * half, texture, texel)
    return Scene("edge", [wall])


def edge_residual_px(image: np.ndarray) -> float:
    """The largest distance of the edge, found row by row to a fraction of a pixel, from
    the straight line fitted through it."""
    grad = np.abs(np.diff(image.astype(float), axis=1))
    rows, xs = [], []
    for r in range(40, image.shape[0] - 40):
        c = int(np.argmax(grad[r]))
        if grad[r, c] < 50 or not 1 <= c < grad.shape[1] - 1:
            continue
        a, b, d = grad[r, c - 1], grad[r, c], grad[r, c + 1]
        rows.append(r)
        xs.append(c + 0.5 + 0.5 * (a - d) / (a - 2 * b + d))
    assert len(rows) > 300, "the edge is not in the image"
    rows_a, xs_a = np.array(rows, float), np.array(xs)
    fit = np.polyfit(rows_a, xs_a, 1)
    return float(np.abs(xs_a - np.polyval(fit, rows_a)).max())


def test_sim_truth_of_unit_0_is_the_ideal_head():
    result = headd("sim", "truth", "--unit", "0")
    assert result.returncode == 0, result.stderr
    truth = json.loads(result.stdout)
    cam = KIEL.camera
    for side in ("left", "right"):
        c = truth[side]
        assert (c["fx"], c["fy"], c["cx"], c["cy"]) == (cam.focal_px, cam.focal_px, cam.cx,
                                                        cam.cy)
        assert c["dist"] == [0.0] * 5 and c["noise_sigma_grey"] == 0.0
        assert c["photometry"] == {"gain": 1.0, "offset_grey": 0.0, "gamma": 1.0,
                                   "vignetting": 0.0}
    assert truth["zero_offsets_deg"] == dict.fromkeys(KIEL.axes, 0.0)
    assert truth["baseline_mm"] == KIEL.geometry.baseline_mm
    assert truth["latency_frames"] == 0.0 and truth["exposure_s"] == 0.0


def test_unit_3_is_within_the_tolerances():
    truth = unit_truth(KIEL, 3, 25.0)
    cam = KIEL.camera
    for side in ("left", "right"):
        c = truth[side]
        assert abs(c["fx"] / cam.focal_px - 1) <= 0.03 and abs(c["fy"] / cam.focal_px - 1) <= 0.03
        assert abs(c["cx"] - cam.cx) <= 15 and abs(c["cy"] - cam.cy) <= 15
        k1, k2, p1, p2, k3 = c["dist"]
        assert -0.35 <= k1 <= 0.05 and abs(p1) <= 0.002 and abs(p2) <= 0.002
        assert all(abs(v) <= 1.5 for v in c["mount_deg"].values())
        assert all(abs(v) <= 2.0 for v in c["centre_offset_mm"].values())
        p = c["photometry"]
        assert abs(p["gain"] - 1) <= 0.15 and abs(p["offset_grey"]) <= 10
        assert 0.9 <= p["gamma"] <= 1.1 and 1.0 <= c["noise_sigma_grey"] <= 3.0
    assert abs(truth["baseline_mm"] - KIEL.geometry.baseline_mm) <= 2.0
    assert all(abs(v) <= 2.0 for v in truth["zero_offsets_deg"].values())
    assert any(abs(v) > 0.1 for v in truth["zero_offsets_deg"].values())
    assert 1.0 <= truth["latency_frames"] <= 2.0
    assert truth["latency_s"] == pytest.approx(truth["latency_frames"] / 25.0)


def test_the_same_number_is_the_same_unit():
    assert unit_truth(KIEL, 7, 25.0) == unit_truth(KIEL, 7, 25.0)
    assert unit_truth(KIEL, 7, 25.0)["left"] != unit_truth(KIEL, 8, 25.0)["left"]
    assert unit_truth(KIEL, 7, 25.0)["left"] != unit_truth(KIEL, 7, 25.0)["right"]


def test_distortion_bends_straight_edges():
    ideal = edge_residual_px(camera(0, edge_scene()).render(REST)[0])
    bent = edge_residual_px(camera(3, edge_scene()).render(REST)[0])
    assert ideal < 0.15
    assert bent > 1.0


def test_photometry_differs_between_the_cameras():
    """A uniformly grey wall: the ideal head sees 128 everywhere with both cameras; a unit
    sees it darker in the corners (vignetting) and differently with each camera."""
    left, right = camera(0, build_scene("blank")).render(REST)
    assert (left == 128).all() and (right == 128).all()
    left, right = (im.astype(float) for im in camera(2, build_scene("blank")).render(REST))
    assert abs(left.mean() - right.mean()) > 2.0
    for im in (left, right):
        assert im[:20, :20].mean() < 0.97 * im[230:250, 246:266].mean()


def test_a_unit_has_sensor_noise():
    ideal = camera(0, build_scene("plane"))
    a, b = ideal.grab(), ideal.grab()
    assert np.array_equal(a.left, b.left)
    unit = camera(1, build_scene("plane"))
    a, b = unit.grab(), unit.grab()                       # the same instant, the same pose
    noise = (a.left.astype(float) - b.left.astype(float)).std() / np.sqrt(2)
    sigma = unit_truth(KIEL, 1, 25.0)["left"]["noise_sigma_grey"]
    assert noise == pytest.approx(sigma, rel=0.2)


def colour_wall_cameras() -> SimStereoCamera:
    """Unit 1's colour cameras, opened, before a plain wall whose colour saturates no
    channel, on lockstep time."""
    texture = np.full((200, 200, 3), (90, 128, 170), np.uint8)
    wall = Surface("colour", np.array([-3000.0, 3000.0, 2000.0]), np.array([1.0, 0, 0]),
                   np.array([0, -1.0, 0]), 6000, 6000, texture, 30.0)
    clock = SimClock()
    cams = SimStereoCamera(KIEL, SimHead(KIEL, clock, unit=1), Scene("colour", [wall]),
                           clock=clock, colour=True)
    cams.open()
    return cams


def test_a_colour_unit_has_sensor_noise_in_every_channel():
    """A colour camera's noise is in each of its three channels, each as strong as the
    unit says (it was in the blue one alone: OpenCV's randn took the one sigma for its
    first channel only)."""
    cams = colour_wall_cameras()
    a, b = cams.grab(), cams.grab()                       # the same instant, the same pose
    assert a.left.shape == (KIEL.camera.height, KIEL.camera.width, 3)
    per_channel = (a.left.astype(float) - b.left.astype(float)).reshape(-1, 3).std(axis=0)
    sigma = unit_truth(KIEL, 1, 25.0)["left"]["noise_sigma_grey"]
    assert per_channel / np.sqrt(2) == pytest.approx([sigma] * 3, rel=0.2)


def test_a_camera_that_has_not_moved_is_drawn_once_and_its_noise_each_frame():
    """The light a still camera's sensor gives is kept (the right camera all through a
    fixation): each frame of the same pose still has noise of its own, and averaged they
    are the noise-free frame; the kept light is not changed by a frame drawn from it."""
    cams = colour_wall_cameras()
    frames = [cams.grab().right for _ in range(16)]       # the same instant, the same pose
    assert not any(np.array_equal(frames[0], f) for f in frames[1:])
    clean = cams.render(REST)[1]
    assert np.array_equal(clean, cams.render(REST)[1])
    noise = np.array([f.astype(float) - clean for f in frames])
    sigma = unit_truth(KIEL, 1, 25.0)["right"]["noise_sigma_grey"]
    assert abs(noise.mean()) < 0.05 and noise.std() == pytest.approx(sigma, rel=0.2)
    sensor = cams._optics.sensors[1]
    light = sensor.photometry(clean)
    kept = light.copy()
    a, b = sensor.expose(light), sensor.expose(light)
    assert np.array_equal(light, kept) and not np.array_equal(a, b)
    assert np.array_equal(sensor.expose(light, noise=False), sensor.apply(clean, noise=False))


@pytest.mark.parametrize("fps", [25.0, 60.0])
def test_frames_arrive_at_the_frame_rate_with_the_units_latency(fps):
    """On the simulator's clock: a grab waits for the next frame; the frames are stamped
    one period apart with their exposure time, and delivered latency_s after it."""
    clock = SimClock()
    cams = camera(4, build_scene("plane"), fps=fps, clock=clock)
    latency = unit_truth(KIEL, 4, fps)["latency_s"]
    stamps, delays = [], []
    for _ in range(8):
        frame = cams.grab()
        stamps.append(frame.t_left)
        delays.append(clock.monotonic() - frame.t_left)
    assert np.diff(stamps) == pytest.approx([1.0 / fps] * 7)
    assert delays == pytest.approx([latency] * 8)
    assert 1.0 / fps <= latency <= 2.0 / fps
    clock.advance(3.5 / fps)                               # a slow consumer skips frames
    assert cams.grab().t_left - stamps[-1] == pytest.approx(4.0 / fps)
    assert cams.timing is not None and cams.timing.skipped == 3


def test_a_moving_axis_blurs_the_image():
    """A unit's exposure integrates the motion: the right camera turning at full speed is
    blurred, at rest it is sharp; the ideal head (no exposure time) never blurs."""
    def sharpness(unit: int) -> tuple[float, float]:
        clock = SimClock()
        head = SimHead(KIEL, clock, unit=unit)
        cams = SimStereoCamera(KIEL, head, build_scene("plane"), clock=clock, fps=25.0)
        cams.open()
        axis = head.by_name["right_vergence"]
        axis.jog_to(-20.0 * axis.spec.counts_per_deg, axis.spec.motor)
        clock.advance(0.06)               # the next frame is exposed near top speed
        frame = cams.grab()
        moving = frame.right
        before, after = (head.joint_angles_at(frame.t_left + dt)["right_vergence"]
                         for dt in (-0.002, 0.002))
        assert abs(after - before) > 0.3              # deg in 4 ms: over 75 deg/s
        clock.advance(1.0)
        still = cams.grab().right
        return tuple(cv2.Laplacian(im, cv2.CV_64F).var() for im in (moving, still))

    moving, still = sharpness(5)
    assert moving < 0.5 * still
    moving, still = sharpness(0)
    assert moving == pytest.approx(still, rel=0.3)


def test_encoder_zeros_are_off_the_true_zeros_in_process():
    clock = SimClock()
    head = SimHead(KIEL, clock, unit=6)
    ctl = SimController(KIEL, clock=clock, head=head)
    ctl.open()
    ctl.activate()
    ctl.home()
    ctl.wait_homed()
    ctl.move({"pan": 10.0, "left_vergence": 5.0})
    ctl.wait_in_position()
    offsets = unit_truth(KIEL, 6, 25.0)["zero_offsets_deg"]
    read = {n: s.position_deg for n, s in ctl.read_state().items()}
    true = head.joint_angles_deg()
    for name in KIEL.axes:
        assert true[name] == pytest.approx(read[name] - offsets[name], abs=0.01)
    ctl.close()


def test_encoder_zeros_are_off_the_true_zeros_over_the_trc_line():
    head = SimHead(KIEL, WALL_CLOCK, unit=6)
    with PmacServer(head, baudrate=115200) as server:
        ctl = TrcController(KIEL, port=server.path, baudrate=115200, timeout_s=1.0)
        ctl.open()
        try:
            ctl.activate()
            ctl.home()
            ctl.wait_homed(timeout_s=20.0)
            ctl.move({"tilt": 4.0})
            ctl.wait_in_position(timeout_s=10.0)
            read = ctl.read_state()["tilt"].position_deg
        finally:
            ctl.close()
    offset = unit_truth(KIEL, 6, 25.0)["zero_offsets_deg"]["tilt"]
    assert read == pytest.approx(4.0, abs=0.01)
    assert head.joint_angles_deg()["tilt"] == pytest.approx(4.0 - offset, abs=0.01)
