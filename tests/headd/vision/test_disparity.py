"""Phase-based disparity on synthetic textured planes with known disparity."""

from __future__ import annotations

import math
import multiprocessing
import subprocess
import sys
import threading
from concurrent.futures import Future, ThreadPoolExecutor

import cv2
import numpy as np
import pytest

from headd.vision import (
    DEFAULT_FILTER,
    DEFAULT_PARAMS,
    GaborFilter,
    PhaseParams,
    center_disparity,
    concurrency,
    dense,
    disparity_map,
    max_levels,
    pyramid,
)
from headd.vision.synthetic import shifted_pair, to_uint8
from tests.conftest import ROOT

SEEDS = (0, 1, 2)


def rms(d: np.ndarray, mask: np.ndarray, truth: float) -> float:
    return float(np.sqrt(np.mean((d[mask] - truth) ** 2)))


def test_pyramid_goes_from_512x480_to_16x15():
    image = np.zeros((480, 512), np.float32)
    levels = pyramid(image, max_levels(image.shape))
    assert [lv.shape for lv in levels] == [(480, 512), (240, 256), (120, 128), (60, 64),
                                           (30, 32), (15, 16)]


def test_gabor_is_dc_free_tuned_and_phase_increases_with_x():
    f = DEFAULT_FILTER
    assert f.sigma_x == pytest.approx(1 / (0.33 * 2 * math.pi / 6))
    assert f.sigma_x / f.sigma_y == pytest.approx(2.0)
    assert abs(f.kernel.sum()) < 1e-6                     # eq. 6: no DC
    x = np.arange(64, dtype=np.float32)
    wave = np.tile(np.cos(2 * math.pi * x / 6.0), (16, 1)).astype(np.float32)
    re, im = f.respond(wave)
    phase = np.unwrap(np.arctan2(im[8, 8:56], re[8, 8:56]))
    slope = np.polyfit(x[8:56], phase, 1)[0]
    assert slope == pytest.approx(2 * math.pi / 6, rel=1e-3)
    flat = f.respond(np.full((16, 64), 200.0, np.float32))
    assert np.abs(flat[0]).max() < 1e-3 and np.abs(flat[1]).max() < 1e-3


@pytest.mark.parametrize("seed", SEEDS)
def test_local_frequency_one_level_is_within_a_tenth_of_a_pixel(seed):
    """Done-when 1: shifts in [-2, 2] px, RMS <= 0.1 px, confidence >= 30 %."""
    for truth in np.linspace(-2.0, 2.0, 9):
        left, right = shifted_pair(float(truth), seed=seed)
        d, confident = disparity_map(left, right, levels=1)
        assert confident.mean() >= 0.30, (truth, confident.mean())
        assert rms(d, confident, truth) <= 0.1, truth


def test_constant_frequency_model_under_reads():
    """The paper's constant-frequency model reads a 1 px shift about 20-40 % short on
    real (broadband) texture — the under-read that eq. 5 removes. One pass, no warp."""
    left, right = shifted_pair(1.0, seed=0)
    const, c1 = disparity_map(left, right, levels=1,
                              params=PhaseParams(model="constant", iterations=1))
    local, c2 = disparity_map(left, right, levels=1, params=PhaseParams(iterations=1))
    assert 0.55 < float(np.median(const[c1])) < 0.85
    assert float(np.median(local[c2])) == pytest.approx(1.0, abs=0.05)


@pytest.mark.parametrize("seed", SEEDS)
def test_coarse_to_fine_recovers_shifts_up_to_40_px(seed):
    """Done-when 2: shifts up to +-40 px, RMS <= 0.2 px."""
    for truth in (-40.0, -33.7, -23.3, -10.2, 5.5, 17.2, 29.9, 40.0):
        left, right = shifted_pair(truth, seed=seed)
        d, confident = disparity_map(left, right)
        assert confident.mean() >= 0.30, truth
        assert rms(d, confident, truth) <= 0.2, truth


def test_coarse_to_fine_holds_to_60_px():
    """What the docstring claims beyond done-when 2: up to +-60 px, RMS <= 0.05 px on
    four textures."""
    for seed in range(4):
        for truth in (-60.0, -50.0, 50.0, 60.0):
            left, right = shifted_pair(truth, seed=seed, margin=64)
            d, confident = disparity_map(to_uint8(left), to_uint8(right))
            assert confident.mean() >= 0.3, (seed, truth)
            assert rms(d, confident, truth) <= 0.05, (seed, truth)


def test_sign_convention_is_x_left_minus_x_right():
    """A bright bar at column 200 in the left image and 190 in the right: d = +10."""
    left = np.full((120, 256), 50, np.uint8)
    right = left.copy()
    left[:, 198:203] = 200
    right[:, 188:193] = 200
    d, confident = disparity_map(left, right)
    near_bar = confident[:, 185:215].any(axis=0)
    assert near_bar.any()
    assert float(np.median(d[:, 185:215][confident[:, 185:215]])) == pytest.approx(10, abs=0.5)


def test_uint8_and_float_inputs_agree():
    left, right = shifted_pair(3.3, seed=4)
    d8, c8 = disparity_map(to_uint8(left), to_uint8(right))
    df, cf = disparity_map(left, right)
    both = c8 & cf
    assert both.mean() > 0.3
    assert float(np.median(np.abs(d8[both] - df[both]))) < 0.02


def test_textureless_input_has_no_confident_pixel_and_no_nan():
    flat = np.full((480, 512), 128, np.uint8)
    d, confident = disparity_map(flat, flat)
    assert not confident.any()
    assert np.isfinite(d).all()
    assert center_disparity(flat, flat, 0) is None
    zero = np.zeros((64, 64), np.float32)
    d, confident = disparity_map(zero, zero)
    assert not confident.any() and np.isfinite(d).all()


def test_one_saturated_pixel_does_not_empty_the_robust_map():
    left, right = shifted_pair(2.0, seed=5)
    left[240, 256] = right[240, 256] = 1e5
    _, robust = disparity_map(left, right)
    _, literal = disparity_map(left, right, params=PhaseParams(confidence_rule="paper"))
    assert robust.mean() > 0.3
    assert literal.mean() < 0.05      # the paper's literal maximum: one pixel rules it


@pytest.mark.parametrize("level", range(6))
def test_center_disparity_at_each_level(level):
    errors = []
    for seed in range(8):
        for fraction in (-1.5, 0.7):
            truth = fraction * 2 ** level
            left, right = shifted_pair(truth, seed=seed)
            dc = center_disparity(left, right, level, window=7)
            if dc is not None:
                errors.append(dc - truth)
    assert len(errors) >= 12
    # A twentieth of this level's pixel, in full-resolution pixels.
    assert float(np.sqrt(np.mean(np.square(errors)))) <= 0.1 * 2 ** level


def test_center_disparity_is_none_when_the_centre_is_blank():
    left, right = shifted_pair(1.0, seed=0)
    left[200:280, 216:296] = right[200:280, 216:296] = 120.0
    assert center_disparity(left, right, 0) is None
    assert center_disparity(left, right, 5) is not None   # coarser: the filter reaches the texture


@pytest.mark.parametrize("left,right,words", [
    (np.zeros((480, 512, 3), np.uint8), np.zeros((480, 512, 3), np.uint8), "2-D grayscale"),
    (np.full((64, 64), np.nan, np.float32), np.zeros((64, 64), np.float32), "NaN"),
    (np.zeros((64, 64), np.float32), np.full((64, 64), np.inf, np.float32), "right image"),
    (np.zeros((64, 64), np.int32), np.zeros((64, 64), np.int32), "dtype int32"),
    (np.zeros((64, 64), np.uint8), np.zeros((64, 60), np.uint8), "differ in shape"),
    ([[1, 2]], np.zeros((64, 64), np.uint8), "numpy array"),
])
def test_invalid_inputs_raise_value_error_naming_the_problem(left, right, words):
    with pytest.raises(ValueError, match=words):
        disparity_map(left, right)


def test_too_small_for_the_levels_asked():
    small = np.zeros((40, 40), np.uint8)
    with pytest.raises(ValueError, match="too small for 6 levels"):
        disparity_map(small, small, levels=6)
    with pytest.raises(ValueError, match="too small for 4 levels"):
        center_disparity(small, small, 3)
    with pytest.raises(ValueError, match="levels must be a positive integer"):
        disparity_map(small, small, levels=0)
    with pytest.raises(ValueError, match="window must be a positive odd integer"):
        center_disparity(small, small, 0, window=4)


def test_filter_parameters_are_the_papers():
    f = GaborFilter()
    assert (f.wavelength_px, f.bandwidth_t, f.aspect, f.size) == (6.0, 0.33, 2.0, 7)


class _InlineExecutor:
    """An executor that runs each job as it is submitted: the dense map on one thread."""

    def submit(self, fn, *args):
        future = Future()
        future.set_result(fn(*args))
        return future


_UNCHECKED = PhaseParams(min_match=0.0, consistency_px=0.0)


@pytest.mark.parametrize("shape,dtype,levels,params", [
    ((480, 512), np.uint8, None, DEFAULT_PARAMS),
    ((481, 333), np.float32, None, DEFAULT_PARAMS),
    ((480, 640), np.uint8, 2, DEFAULT_PARAMS),
    ((200, 640), np.uint8, None, DEFAULT_PARAMS),          # 100 grid rows
    ((480, 512), np.uint8, None, PhaseParams(row_step=1)),
    ((480, 512), np.float32, None, _UNCHECKED),           # no right map, no match check
])
def test_helper_thread_gives_the_single_thread_map_bit_for_bit(monkeypatch, shape, dtype,
                                                               levels, params):
    assert shape[0] * shape[1] >= dense._HELPER_MIN_PIXELS   # the helper may be used
    left, right = shifted_pair(-7.4, shape, seed=6)
    if dtype == np.uint8:
        left, right = to_uint8(left), to_uint8(right)
    monkeypatch.setattr(dense.HELPER_CHOICE, "helper_pays", lambda: True)
    threaded = disparity_map(left, right, levels, params=params)
    monkeypatch.setattr(dense.HELPER_CHOICE, "helper_pays", lambda: False)
    unhelped = disparity_map(left, right, levels, params=params)
    monkeypatch.setattr(dense.HELPER_CHOICE, "helper_pays", lambda: True)
    monkeypatch.setattr(concurrency, "_helper_thread", _InlineExecutor)
    inline = disparity_map(left, right, levels, params=params)
    for other in (unhelped, inline):
        assert np.array_equal(threaded[0], other[0])
        assert np.array_equal(threaded[1], other[1])


def test_a_job_the_helper_has_not_started_is_made_by_whoever_wants_it():
    """On a busy machine the helper may not run for milliseconds: a job it has not
    started is made on the thread that asks for its result, and the helper skips it; one
    it has started is waited for."""
    release, started = threading.Event(), threading.Event()

    def hold() -> str:
        started.set()
        release.wait(timeout=30)
        return threading.current_thread().name

    holding = concurrency.HelperJob(hold)
    assert started.wait(timeout=30)
    queued = concurrency.HelperJob(lambda: threading.current_thread().name)
    assert queued.result() == threading.current_thread().name    # taken back
    release.set()
    assert holding.result() != threading.current_thread().name   # the helper's own


def test_the_helper_is_used_where_it_was_measured_faster_and_the_other_way_kept_tried():
    choice = concurrency.HelperChoice()
    half = choice.KEPT // 2
    first = []
    for _ in range(2 * half):                # each way tried in turn, as maps record them
        first.append(choice.helper_pays())
        choice.record(first[-1], 1.0, 1)
    assert first == [True] * half + [False] * half
    for slow_way in (False, True):           # then the machine changes: the other is faster
        for _ in range(choice.KEPT):
            choice.record(slow_way, 2.0, 1)
            choice.record(not slow_way, 1.0, 1)
        ways = [choice.helper_pays() for _ in range(4 * choice.TRY_EVERY)]
        assert ways.count(slow_way) == 4      # every TRY_EVERY-th map, the slower way


_FAULTS_SCRIPT = """
import resource
import cv2
import numpy as np
from headd.vision import disparity_map
from headd.vision.synthetic import shifted_pair, to_uint8
pairs = [tuple(map(to_uint8, shifted_pair(-20 + 6 * i, (480, 512), seed=i))) for i in range(8)]
bm = cv2.StereoBM_create(numDisparities=64, blockSize=9)
for left, right in pairs:
    disparity_map(left, right)
faults = []
for k in range(3):
    for left, right in pairs:
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        disparity_map(left, right)
        faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
        bm.compute(left, right)
print(int(np.median(faults)))
"""


def test_maps_beside_stereo_bm_do_not_fault_their_memory_in_again():
    """As ``headd bench vision`` makes them: maps first, then in turn with StereoBM. With
    glibc's thresholds left to its dynamic rule, each 512x480 map then faulted in again
    about 1200-1400 pages that glibc had given back after the map before, in 5 of 6
    fresh processes (the rule's state is the process's and depends on its history):
    three processes here, each must keep its memory."""
    for _ in range(3):
        out = subprocess.run([sys.executable, "-c", _FAULTS_SCRIPT], capture_output=True,
                             text=True, timeout=300, cwd=ROOT)
        assert out.returncode == 0, out.stderr
        assert int(out.stdout) <= 50, f"median page faults per map: {out.stdout.strip()}"


def _map_digest(seed: int) -> tuple[float, int]:
    left, right = shifted_pair(4.2, (480, 512), seed=seed)
    d, confident = disparity_map(to_uint8(left), to_uint8(right))
    return float(d.sum()), int(confident.sum())


def test_a_forked_child_makes_its_own_helper_thread():
    """The parent's helper thread does not exist in a forked child: the child must not
    wait for it (the linear-unit experiment forks its workers)."""
    expected = _map_digest(7)
    assert concurrency._helper is not None          # the parent has a helper thread
    with multiprocessing.get_context("fork").Pool(1) as pool:
        assert pool.apply_async(_map_digest, (7,)).get(timeout=60) == expected


def test_maps_from_several_threads_at_once_share_the_helper_correctly():
    expected = [_map_digest(seed) for seed in range(4)]
    with ThreadPoolExecutor(max_workers=4) as callers:
        for _ in range(2):
            assert list(callers.map(_map_digest, range(4))) == expected


def test_maps_still_work_once_the_helper_refuses_work(monkeypatch):
    """At interpreter shutdown concurrent.futures refuses new work; a thread that is
    still running must still get its map (made on that thread)."""
    expected = _map_digest(3)
    refusing = ThreadPoolExecutor(max_workers=1)
    refusing.shutdown()
    monkeypatch.setattr(concurrency, "_helper", refusing)
    assert _map_digest(3) == expected


def test_a_map_made_on_the_helper_thread_itself_does_not_wait_for_itself():
    expected = _map_digest(5)
    on_helper = concurrency._helper_thread().submit(_map_digest, 5)
    assert on_helper.result(timeout=30) == expected


def _threads_and_map(seed: int) -> tuple[int, tuple[float, int]]:
    return cv2.getNumThreads(), _map_digest(seed)


def test_a_fork_during_another_threads_map_leaves_the_child_whole():
    """Forked while another thread was inside opencv_serial() (OpenCV set to one thread)
    or holding its lock, the child gets OpenCV's own setting back and a free lock."""
    setting = cv2.getNumThreads()
    expected = _map_digest(8)
    fork = multiprocessing.get_context("fork")
    with concurrency.opencv_serial():
        with fork.Pool(1) as pool:
            assert pool.apply_async(_threads_and_map, (8,)).get(timeout=60) == \
                (setting, expected)
    with concurrency._serial_lock:
        with fork.Pool(1) as pool:
            assert pool.apply_async(_threads_and_map, (8,)).get(timeout=60) == \
                (setting, expected)
    with concurrency.HELPER_CHOICE._lock:       # held while a map records its time
        with fork.Pool(1) as pool:
            assert pool.apply_async(_threads_and_map, (8,)).get(timeout=60) == \
                (setting, expected)
