"""Interaction Range §III on the simulator: the linear unit carries each of ten objects to
100 random platform positions in 300-1500 mm; at each the head fixates the object in the closed
vergence loop and measures its depth by the three cues, and the static-parallel pair is
taken for comparison. Ground truth is the platform's distance, as in the paper: the
objects' placement error on the platform (+-3 cm) is a bias the cues cannot know.

The procedure per position, as on the real head: both cameras turn to the object's
colour centroid (a saccade per camera, from the segmentation), then the vergence loop
brings the centre disparity to zero at the finest pyramid level (a lock that leaves the
object's colour centroids apart in the two images is refused: a repeated pattern's false
match), then the verged colour pair gives the cues, and the parallel pair gives static
stereo.
"""

from __future__ import annotations

import math
import multiprocessing
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from headd.assembly import Head
from headd.control import FixationFailed
from headd.depth.cues import (
    familiar_size_depth,
    segment_hue,
    static_stereo_depth,
    stereo_disparity_depth,
    vergence_depth,
)
from headd.drivers.interface import StereoFrame
from headd.drivers.model import HUMANOID, HeadModel
from headd.explorer import Explorer, ExploreSettings
from headd.sim.photos import require_photos
from headd.sim.scene import RailObject, Scene, check_textures, linear_unit_scene, rail_objects
from headd.simrig import SimRig

CUES = ("vergence", "fs", "sd")
RANGE_MM = (300.0, 1500.0)
AIM_STEPS = 2            # centroid saccades per camera (the optical centre moves with the angle)
START_LEVEL = 1          # after the saccades the disparity is a few px: level 1 sees +-6
# The servo holds the encoder, not the shaft: every move ends within half a count of its
# target (0.09 deg here), unseen by the encoder: the vergence resolution of the paper.
SETTLE_ERROR_COUNTS = 0.5
# At convergence the object's colour centroid must lie at one place in both images: within
# two encoder counts of vergence (1.9 px), or a twentieth of its width near the head, where
# the verged cameras see its face foreshortened each its own way (3.4 px at 0.3 m). A lock
# further off matched a repeated pattern one period away (a circuit board's photograph).
OUTLINE_TOLERANCE_COUNTS = 2.0
OUTLINE_TOLERANCE_WIDTH = 0.05
PARALLEL = {"pan": 0.0, "tilt": 0.0, "left_vergence": 0.0, "right_vergence": 0.0}


@dataclass
class Sample:
    """One object at one platform position: every cue's depth (None when it failed)."""

    object_index: int
    platform_mm: float                   # the ground truth the experiment knows
    estimates: dict[str, float | None] = field(default_factory=dict)
    cycles: int = 0                      # vergence cycles to convergence, -1 if it failed
    residual_px: float = 0.0             # centre disparity still measured at convergence
    reason: str = ""

    def to_json(self) -> dict[str, Any]:
        return {"object": self.object_index, "platform_mm": round(self.platform_mm, 3),
                "estimates": {k: (None if v is None else round(v, 3))
                              for k, v in self.estimates.items()},
                "cycles": self.cycles, "residual_px": round(self.residual_px, 4),
                "reason": self.reason}


def platform_positions(positions: int, seed: int) -> np.ndarray:
    """The random positions, drawn once beforehand and used for every object (the paper)."""
    return np.random.default_rng(seed).uniform(*RANGE_MM, positions)


def run_linear_unit(*, positions: int = 100, objects: int = 10, seed: int = 0,
                    model: HeadModel = HUMANOID, workers: int | None = None,
                    progress: Callable[[int, int], None] | None = None,
                    unit: int = 0, calibration: str | None = None,
                    textures: str = "procedural") -> list[Sample]:
    """Every object at ``positions`` random platform positions; the work runs in
    ``workers`` processes (default: one per core), each task on its own simulated head,
    ``progress(done, total)`` as tasks finish; ``unit``: the simulated unit (0: the
    ideal head); ``calibration``: its calibration file (checked by
    :func:`headd.simrig.rig_config`), applied as ``headd explore --calibration`` does;
    ``textures``: the scenes' (:data:`~headd.sim.names.TEXTURE_SETS`). The result does
    not depend on ``workers``."""
    check_textures(textures)
    if textures == "photos":
        require_photos()                # here, not in each worker
    platform = platform_positions(positions, seed)
    count = min(objects, len(rail_objects(seed)))
    # Tasks of an object and a slice of its positions: enough of them for a lively
    # progress bar and an even load, few enough that homing a head per task is cheap.
    chunk = max(1, -(-positions // 5))
    tasks = [(k, i // chunk, [float(z) for z in platform[i:i + chunk]])
             for k in range(count) for i in range(0, positions, chunk)]
    total = count * positions
    workers = workers or min(len(tasks), os.cpu_count() or 1)
    samples: list[Sample] = []
    if workers <= 1:
        for k, part, zs in tasks:
            samples.extend(_measure_task(k, part, zs, seed, model, unit, calibration,
                                         textures))
            if progress is not None:
                progress(len(samples), total)
        return samples
    # Spawned, not forked: a fork copies this process with its other threads' state — its
    # OpenCV pool's condition variable with waiters the child has not, so the worker's
    # cv2.setNumThreads(1) waited for good (the suite's run never ended: the pool's
    # shutdown waited on it after the test's timeout), and Zenoh's or a test runner's
    # locks and pipes alike.
    with ProcessPoolExecutor(max_workers=workers, initializer=_one_thread_per_worker,
                             mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = [pool.submit(_measure_task, k, part, zs, seed, model, unit, calibration,
                               textures) for k, part, zs in tasks]
        for fut in futures:
            samples.extend(fut.result())
            if progress is not None:
                progress(len(samples), total)
    return samples


def _one_thread_per_worker() -> None:
    """The pool has a process per core: OpenCV's own threads in each would only contend
    for the same cores (a task's CPU time 7 % more with them)."""
    cv2.setNumThreads(1)


def _measure_task(index: int, part: int, platform: list[float], seed: int,
                  model: HeadModel, unit: int = 0,
                  calibration: str | None = None,
                  textures: str = "procedural") -> list[Sample]:
    obj = rail_objects(seed)[index]
    scenes = [linear_unit_scene(obj, z, seed, textures) for z in platform]
    # One head per task, the scene changing under it: its servo settles where its own
    # seed says.
    with SimRig.build(scenes[0], model, seed=(seed * 100 + index) * 100 + part,
                      settle_error_counts=SETTLE_ERROR_COUNTS, colour=True, unit=unit,
                      calibration=calibration) as rig:
        return [_measure(rig, rig.assembled, scene, obj, index, z)
                for z, scene in zip(platform, scenes, strict=True)]


def _measure(rig: SimRig, head: Head, scene: Scene, obj: RailObject, index: int,
             platform_mm: float) -> Sample:
    """One object at one platform position: aim, verge, the cues, then static stereo.
    The cameras see the head where it truly is (``rig.true_joints()``); headd knows
    only what its encoders say."""
    model, cameras = head.model, head.cameras
    rig.show(scene)
    sample = Sample(index, platform_mm)
    # The one-surface check is for free gaze: here the object is known to be at the
    # centre, and a small one in front of a wall would fail it by design.
    explorer = Explorer(head.aiming, _GreyFrames(cameras), model, rig.clock,
                        ExploreSettings(surface_check=False))
    try:
        for _ in range(AIM_STEPS):
            joints = _aim_at_colour(cameras.render(rig.true_joints()), model,
                                    explorer.joints(), obj.hue)
            explorer.move_and_settle(joints)
        aimed = explorer.joints()
        fixation = explorer.converge(start_level=START_LEVEL)
        try:
            _check_outline(cameras.render(rig.true_joints()), model, obj.hue)
        except FixationFailed:
            explorer.move_and_settle(aimed)     # a false lock's angles measure nothing
            raise
        joints, sample.residual_px, sample.cycles = (fixation.joints, fixation.residual_px,
                                                     fixation.cycles)
    except FixationFailed as err:
        sample.cycles, sample.reason = -1, str(err)
        joints = explorer.joints()
    # The loop's joints are those at its last frame's exposure, the cameras' latency (up
    # to two frames) before its last step ended; the pair rendered now is of the head
    # where it is now, so its cue takes the joints read now (with the loop's, unit 3's
    # active stereo was 116 mm off at far range, against 32 mm with no latency).
    explorer.motion.wait_in_position(timeout_s=explorer.settings.settle_timeout_s)
    now = explorer.joints()
    left, right = cameras.render(rig.true_joints())
    sample.estimates["vergence"] = vergence_depth(joints, model).z_mm
    sample.estimates["fs"] = familiar_size_depth(right, obj.hue, obj.width_mm, model).z_mm
    sample.estimates["sd"] = stereo_disparity_depth(left, right, obj.hue, model, now).z_mm
    # Static-parallel stereo: the same head with its vergence axes driven to zero (so
    # within half a count of parallel, as a fixed rig is within its calibration).
    try:
        explorer.move_and_settle(PARALLEL)
        left0, right0 = cameras.render(rig.true_joints())
        sample.estimates["static_bm"] = static_stereo_depth(left0, right0, obj.hue,
                                                            model).z_mm
    except FixationFailed as err:
        sample.estimates["static_bm"] = None
        sample.reason = sample.reason or f"parallel: {err}"
    return sample


def _check_outline(pair: tuple[np.ndarray, np.ndarray], model: HeadModel, hue: int) -> None:
    """Raise FixationFailed when the object's colour centroid lies further apart in the
    two images of the converged pair than :data:`OUTLINE_TOLERANCE_COUNTS` (or
    :data:`OUTLINE_TOLERANCE_WIDTH` of its width): the loop locked onto a false match."""
    cols = []
    for image in pair:
        mask = segment_hue(image, hue)
        if mask.sum() < 4:
            raise FixationFailed("the object left the view while the cameras verged")
        cols.append(np.nonzero(mask)[1])
    offset = float(cols[0].mean() - cols[1].mean())
    cam = model.camera
    count_px = cam.focal_px * math.tan(math.radians(model.axes["left_vergence"].resolution_deg))
    width_px = float(np.percentile(cols[1], 98) - np.percentile(cols[1], 2))
    tolerance = max(OUTLINE_TOLERANCE_COUNTS * count_px, OUTLINE_TOLERANCE_WIDTH * width_px)
    if abs(offset) > tolerance:
        raise FixationFailed(f"false lock: at convergence the object's colour centroid is "
                             f"{offset:+.1f} px apart in the two images (allowed "
                             f"{tolerance:.1f}), a repeated pattern matched off its place")


def _aim_at_colour(pair: tuple[np.ndarray, np.ndarray], model: HeadModel,
                   joints: dict[str, float], hue: int) -> dict[str, float]:
    """From the pair seen at ``joints``, turn each camera so the object's colour centroid
    comes to its image centre (vergence positive inward: the left camera turns right for
    a centroid right of centre, the right camera left for one left of centre). Raises
    FixationFailed when it is not seen."""
    cam = model.camera
    out = dict(joints)
    for name, image, sign in (("left_vergence", pair[0], 1.0), ("right_vergence", pair[1], -1.0)):
        mask = segment_hue(image, hue)
        if mask.sum() < 4:
            raise FixationFailed(f"the object is not in the {name.split('_')[0]} camera's view")
        u = float(np.nonzero(mask)[1].mean())
        out[name] = joints[name] + sign * math.degrees(math.atan2(u - cam.cx, cam.focal_px))
    return out


class _GreyFrames:
    """The vergence loop works on grey frames; the cues need the colour ones."""

    def __init__(self, cameras: Any) -> None:
        self.cameras = cameras
        self.paced = cameras.paced          # whether a grab waits, as the loop must know

    def grab(self) -> StereoFrame:
        frame = self.cameras.grab()
        return StereoFrame(cv2.cvtColor(frame.left, cv2.COLOR_BGR2GRAY),
                           cv2.cvtColor(frame.right, cv2.COLOR_BGR2GRAY),
                           frame.t_left, frame.t_right, frame.sequence)


# ---- Table I ----------------------------------------------------------------------------------
RANGES = {"near": (300.0, 700.0), "middle": (700.0, 1100.0), "far": (1100.0, 1500.0)}
METHODS = ("vergence", "fs", "sd", "vergence+fs", "sd+fs", "vergence+sd", "vergence+fs+sd",
           "ours", "static_bm")


# Interaction Range Table I, mean (std) in mm per range, for the methods it measured (its
# static-parallel row is OpenCV's block matching; its SVS row has no counterpart here).
PAPER_TABLE_I: dict[str, dict[str, tuple[float, float]]] = {
    "vergence": {"near": (6.37, 5.51), "middle": (20.75, 11.79), "far": (38.85, 32.92)},
    "fs": {"near": (27.22, 6.12), "middle": (11.82, 9.46), "far": (76.68, 38.47)},
    "sd": {"near": (14.91, 15.32), "middle": (16.78, 12.84), "far": (100.92, 51.56)},
    "vergence+fs": {"near": (8.26, 5.40), "middle": (16.81, 10.41), "far": (80.83, 54.67)},
    "sd+fs": {"near": (17.46, 11.60), "middle": (13.05, 10.84), "far": (106.15, 41.03)},
    "vergence+sd": {"near": (8.86, 7.36), "middle": (17.46, 10.54), "far": (72.75, 41.97)},
    "vergence+fs+sd": {"near": (10.33, 6.79), "middle": (15.23, 8.95), "far": (84.74, 38.80)},
    "static_bm": {"near": (207.89, 45.73), "middle": (38.29, 34.63), "far": (97.14, 75.53)},
}


def method_estimates(samples: list[Sample]) -> dict[str, np.ndarray]:
    """Every method's depth per sample (NaN where it failed): the single cues, the paper's
    leave-one-out inverse-variance combinations, ours (all three cues, each object
    calibrated on the other nine), and static-parallel StereoBM."""
    from headd.depth.fusion import COMBINATIONS, ours_leave_one_group_out, paper_fusion

    truth = np.array([s.platform_mm for s in samples])
    groups = np.array([s.object_index for s in samples])
    raw = {m: np.array([np.nan if s.estimates.get(m) is None else s.estimates[m]
                        for s in samples]) for m in (*CUES, "static_bm")}
    out = dict(raw)
    for combo in COMBINATIONS:
        out["+".join(combo)] = paper_fusion(raw, truth, combo)
    out["ours"] = ours_leave_one_group_out(raw, truth, groups, CUES)
    return {m: out[m] for m in METHODS}


def position_errors(samples: list[Sample], estimates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The paper's error (its footnote 1): per platform position, the absolute difference
    between the estimate averaged over the objects and the actual depth. Returns
    (positions, errors); a position where every object failed has NaN."""
    truth = np.array([s.platform_mm for s in samples])
    positions = np.unique(truth)
    errors = np.full(len(positions), np.nan)
    for i, z in enumerate(positions):
        values = estimates[truth == z]
        values = values[np.isfinite(values)]
        if len(values):
            errors[i] = abs(float(values.mean()) - z)
    return positions, errors


def table_i(samples: list[Sample]) -> dict[str, dict[str, dict[str, float | int | None]]]:
    """Mean and standard deviation (mm) of the position errors per range and method, and
    how many positions had no estimate at all ("missing")."""
    estimates = method_estimates(samples)
    table: dict[str, dict[str, dict[str, float | int | None]]] = {}
    for name, (lo, hi) in RANGES.items():
        row: dict[str, dict[str, float | int | None]] = {}
        for method, values in estimates.items():
            positions, errors = position_errors(samples, values)
            inside = (positions >= lo) & (positions < hi) if hi < RANGES["far"][1] else \
                (positions >= lo) & (positions <= hi)
            e = errors[inside]
            ok = e[np.isfinite(e)]
            row[method] = {"mean": round(float(ok.mean()), 2) if len(ok) else None,
                           "std": round(float(ok.std(ddof=1)), 2) if len(ok) > 1 else None,
                           "missing": int((~np.isfinite(e)).sum())}
        table[name] = row
    return table


# ---- figures --------------------------------------------------------------------------------
FIGURES = {
    "linear-unit-cues.png": ("Mean estimation error of the cues (Fig. 5)",
                             ("vergence", "fs", "sd")),
    "linear-unit-fusion.png": ("Mean estimation error of the combinations (Fig. 7)",
                               ("vergence+fs", "sd+fs", "vergence+sd", "vergence+fs+sd", "ours")),
    "linear-unit-stereo.png": ("Active vs static-parallel stereo (Fig. 8)", ("sd", "static_bm")),
}
RUNNING_WINDOW = 8          # the paper's running average, in data points


def running_mean(values: np.ndarray, window: int = RUNNING_WINDOW) -> np.ndarray:
    """Mean over ``window`` consecutive finite values, centred (the paper's lower plots)."""
    v = np.asarray(values, float)
    out = np.full(len(v), np.nan)
    half = window // 2
    for i in range(len(v)):
        part = v[max(0, i - half):i + window - half]
        part = part[np.isfinite(part)]
        if len(part):
            out[i] = part.mean()
    return out


def write_table_i_figures(samples: list[Sample], directory: str) -> list[str]:
    """PNGs of the error against depth (running average of 8 positions) like Interaction Range's
    Fig. 5, 7 and 8."""
    from pathlib import Path

    from headd.experiments.plots import line_plot
    from headd.pictures import ensure_directory

    estimates = method_estimates(samples)
    out = []
    ensure_directory(directory)
    for name, (title, methods) in FIGURES.items():
        series = {}
        for m in methods:
            positions, errors = position_errors(samples, estimates[m])
            series[m] = (positions.tolist(), running_mean(errors).tolist())
        path = Path(directory) / name
        line_plot(series, path, title=f"{title}, running mean of {RUNNING_WINDOW}",
                  xlabel="depth [mm]", ylabel="error [mm]")
        out.append(str(path))
    return out
