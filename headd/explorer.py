"""The action-perception cycle of Hansen & Sommer §5.3: confidence map -> gaze point -> saccade ->
vergence -> depth -> next point, over a region of azimuth and elevation.

It drives any motion controller and stereo camera through the driver interface, and
waits only through the injected clock: on the simulator's lockstep clock a whole
exploration runs in simulated time, as fast as the computer allows; on a real head,
at the cameras' pace.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import cv2
import numpy as np

from headd.config import DaemonSection
from headd.drivers.clock import Clock
from headd.drivers.errors import FaultError, HeadError, HeadTimeoutError, is_link_error
from headd.drivers.interface import MotionController, StereoCamera, StereoFrame
from headd.drivers.model import HeadModel
from headd.control import (FAST, Candidate, VergenceController, VergenceGains, VergenceStep,
                           candidates, saccade, within_limits)
from headd.depth import DepthMap, fixation_direction, symmetric_angles, triangulate
from headd.depth.cues import fixation_cues
from headd.vision import (center_disparity, confidence_energy, correlation_shift, disparity_map,
                          max_levels, patch_similarity)

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ExploreSettings:
    azimuth: tuple[float, float] = DaemonSection().azimuth      # the daemon's default region
    elevation: tuple[float, float] = DaemonSection().elevation
    gains: VergenceGains = FAST
    cycle_s: float = 0.04               # one frame at 25 Hz
    max_cycles: int = 60                # per fixation
    max_blind_cycles: int = 8           # cycles in a row with nothing confident: give up
    max_climbs: int = 3                 # returns to a coarser level before giving up
    search_px: int = 8                  # correlation search range, coarsest level pixels
    min_similarity: float = 0.45        # least centre half-patch correlation at convergence
    surface_check: bool = True          # a small object before a wall fails it: off there
    surface_check_px: int = 24          # radius of the one-surface check at convergence
    surface_spread_px: float = 0.35     # 90 % of it within this of a plane
    gaze_level: int = 2                 # the confidence map's level (128x120 at 512x480)
    gaze_window: int = 3                # its local maxima: strict in this neighbourhood
    finest_level: int = 0
    converge_px: float = 0.25
    start_distance_mm: float = 3000.0   # the vergence each new view starts from
    elevation_margin_deg: float = 1.0   # candidates this far outside the range still count
    settle_timeout_s: float = 5.0
    max_points: int | None = None


@dataclass
class DepthPoint:
    azimuth_deg: float
    elevation_deg: float
    z_mm: float
    gamma_deg: float
    cycles: int
    seconds: float
    residual_px: float
    joints: dict[str, float]
    z_true_mm: float | None = None
    # Every cue's estimate and sigma at this fixation, and their fusion (docs/messages.md, depth-point).
    cues: dict[str, dict[str, Any]] = field(default_factory=dict)
    fused: dict[str, float | None] = field(default_factory=dict)

    @property
    def relative_error(self) -> float | None:
        if self.z_true_mm is None:
            return None
        return abs(self.z_mm - self.z_true_mm) / self.z_true_mm

    def to_json(self) -> dict[str, Any]:
        out = asdict(self)
        out["relative_error"] = self.relative_error
        return out


@dataclass
class ExploreResult:
    points: list[DepthPoint] = field(default_factory=list)
    failures: list[dict[str, Any]] = field(default_factory=list)
    depth_map: DepthMap = field(default_factory=DepthMap)
    views: int = 0
    cycles: int = 0
    seconds: float = 0.0
    outcome: str = ""

    def to_json(self) -> dict[str, Any]:
        return {"points": [p.to_json() for p in self.points], "failures": self.failures,
                "map": self.depth_map.to_json(), "views": self.views, "cycles": self.cycles,
                "seconds": round(self.seconds, 3), "outcome": self.outcome}


class FixationFailed(Exception):
    """This gaze point could not be fixated (the reason is the message)."""


class Cancelled(Exception):
    """The exploration or fixation was stopped from outside."""


class Explorer:
    """Runs fixations and explorations on one head. ``truth`` (simulation only) gives the
    true distance of the point on the right camera's axis; ``on_point`` and
    ``on_cycle`` let a caller publish as the exploration goes."""

    def __init__(self, motion: MotionController, cameras: StereoCamera, model: HeadModel,
                 clock: Clock, settings: ExploreSettings = ExploreSettings(), *,
                 truth: Callable[[dict[str, float]], float | None] | None = None,
                 on_point: Callable[[DepthPoint], None] | None = None,
                 on_cycle: Callable[[VergenceStep], None] | None = None,
                 on_view: Callable[[int, int], None] | None = None,
                 cancel: threading.Event | None = None) -> None:
        self.motion = motion
        self.cameras = cameras
        self.model = model
        self.clock = clock
        self.settings = settings
        self.truth = truth
        self.on_point = on_point
        self.on_cycle = on_cycle
        self.on_view = on_view
        self.cancel = cancel or threading.Event()
        cam = model.camera
        # The loop starts one level above the pyramid's top (32x30 at 512x480): there the
        # correlation search has enough pixels; phase takes over below it.
        self.coarsest_level = max(0, max_levels((cam.height, cam.width)) - 2)
        self.cycles = 0
        self.converged_frame: StereoFrame | None = None
        # A vergence count moves the image by f tan(resolution): a loop asked for less than
        # half of that would chase between two counts for ever (0.96 px for the humanoid head).
        count_px = cam.focal_px * math.tan(math.radians(
            model.axes["left_vergence"].resolution_deg))
        self.converge_px = max(settings.converge_px, 0.55 * count_px)

    # ---- one fixation --------------------------------------------------------------------
    def joints(self) -> dict[str, float]:
        return {n: s.position_deg for n, s in self.motion.read_state().items()}

    def check_cancel(self) -> None:
        if self.cancel.is_set():
            raise Cancelled("stopped")

    def move_and_settle(self, targets: dict[str, float]) -> None:
        """Move and wait in position; a fault or a timeout makes this gaze point fail,
        a cancel stops the wait at once."""
        self.check_cancel()
        self.motion.move(targets)
        try:
            self.motion.wait_in_position(list(targets), timeout_s=self.settings.settle_timeout_s,
                                         poll_s=self.settings.cycle_s / 4,
                                         check=self.check_cancel)
        except (FaultError, HeadTimeoutError) as err:
            raise FixationFailed(str(err)) from err

    def converge(self, start_level: int | None = None) -> tuple[dict[str, float], float, int]:
        """Vergence from the coarsest level (or ``start_level``, when the cameras are known
        to be nearly verged already) down: the joints at convergence, the residual Dc at
        the finest level (px) and the cycles it took. Raises FixationFailed."""
        s = self.settings
        vc = VergenceController(s.gains, self.model.camera.focal_px,
                                coarsest_level=self.coarsest_level,
                                finest_level=s.finest_level, converge_px=self.converge_px)
        vc.reset(start_level)
        left = self.model.axes["left_vergence"]
        blind = climbs = 0
        for cycle in range(1, s.max_cycles + 1):
            self.check_cancel()
            frame = self.cameras.grab()
            state = self.motion.read_state()
            asked = vc.level
            level, dc = self.measure_centre(frame.left, frame.right, asked)
            if level > asked:
                climbs += 1
                if climbs > s.max_climbs:
                    raise FixationFailed("the pyramid levels disagree about the disparity "
                                         "(a depth edge, or texture at one scale only)")
            step = vc.step(dc, level)
            self.cycles += 1
            if self.on_cycle is not None:
                self.on_cycle(step)
            blind = blind + 1 if dc is None else 0
            if blind >= s.max_blind_cycles:
                raise FixationFailed(f"nothing confident at the centre for {blind} cycles")
            if step.converged:
                self.converged_frame = frame          # what the cues measure on
                joints = {n: st.position_deg for n, st in state.items()}
                if not s.surface_check:
                    return joints, float(step.dc_px), cycle
                return joints, self.check_surface(frame.left, frame.right), cycle
            if step.delta_deg:
                target = state["left_vergence"].position_deg + step.delta_deg
                if not left.within_limits(target):
                    raise FixationFailed(f"left vergence {target:.2f} deg would leave its "
                                         f"soft limits [{left.min_deg:g}, {left.max_deg:g}]")
                self.motion.move({"left_vergence": target})
            self.clock.sleep(s.cycle_s)
        raise FixationFailed(f"not converged after {s.max_cycles} cycles")

    def measure_centre(self, left: np.ndarray, right: np.ndarray,
                       level: int) -> tuple[int, float | None]:
        """Dc at ``level`` in the paper's 3x3 window; if that is blank, in a 7x7 one; if
        still nothing, one level coarser (some texture is confident at one scale only).
        Returns the level that measured, and Dc or None. At the coarsest control level,
        where a vergence loop starts, Dc comes from a correlation search instead, whose
        range (+-``search_px`` of that level) phase does not have."""
        if level == self.coarsest_level:
            found = correlation_shift(left, right, level, max_shift=self.settings.search_px)
            if found is not None:
                return level, found[0]
            # Nothing alike over the whole patch (it may span two depths): the phase,
            # local to the centre, may still see it.
        tries = [(level, 3), (level, 7)]
        if level < self.coarsest_level:
            tries.append((level + 1, 3))
        for lv, window in tries:
            dc = center_disparity(left, right, lv, window=window)
            if dc is not None:
                return lv, dc
        return level, None

    def check_surface(self, left: np.ndarray, right: np.ndarray) -> float:
        """After convergence: the dense disparity around the centre must lie on one surface.
        A plane d = a + b x + c y is fitted to it (a slanted wall fits one); a fixation on
        a depth edge, where the filter mixed two surfaces, leaves residuals spread over
        both. Returns the disparity the plane gives at the centre (a refined residual)."""
        s = self.settings
        similarity = patch_similarity(left, right)
        if similarity < s.min_similarity:
            raise FixationFailed(f"false convergence, or beside an occluding edge: a half of "
                                 f"the centre patches correlates only {similarity:.2f}")
        h, w = left.shape
        r = s.surface_check_px
        cy, cx = h // 2, w // 2
        win = (slice(cy - 2 * r, cy + 2 * r), slice(cx - 2 * r, cx + 2 * r))
        d, ok = disparity_map(np.ascontiguousarray(left[win]),
                              np.ascontiguousarray(right[win]), levels=3)
        ys, xs = np.mgrid[-2 * r:2 * r, -2 * r:2 * r]
        near = ok & (xs ** 2 + ys ** 2 <= r * r)
        if near.sum() < 40:
            raise FixationFailed("too little measured around the fixation point")
        A = np.column_stack([np.ones(near.sum()), xs[near], ys[near]])
        coef, *_ = np.linalg.lstsq(A, d[near], rcond=None)
        spread = np.percentile(np.abs(d[near] - A @ coef), 90)
        if spread > s.surface_spread_px:
            raise FixationFailed(f"depth edge at the fixation point: the disparity around it "
                                 f"departs from a plane by {spread:.2f} px")
        return float(coef[0])

    def measure(self, t0: float, cycles: int, joints: dict[str, float],
                residual_px: float) -> DepthPoint:
        """Depth by eq. 9 from the encoder angles, the left angle corrected by the residual
        disparity still measured at convergence."""
        f = self.model.camera.focal_px
        left = joints["left_vergence"] + math.degrees(math.atan2(residual_px, f))
        fix = triangulate(left, joints["right_vergence"], self.model.geometry.baseline_mm)
        if fix is None:
            raise FixationFailed("the optical axes do not meet in front of the head")
        az, el = fixation_direction(fix, joints["pan"], joints["tilt"])
        return DepthPoint(az, el, fix.z_mm, fix.gamma_deg, cycles, self.clock.monotonic() - t0,
                          residual_px, joints, self.truth(joints) if self.truth else None)

    def fixate(self, direction: np.ndarray) -> DepthPoint:
        """Saccade the right camera onto ``direction``, verge, and measure."""
        t0 = self.clock.monotonic()
        plan = saccade(self.model, self.joints(), direction)
        if plan is None:
            raise FixationFailed("no saccade to it within the soft limits")
        self.move_and_settle(plan)
        joints, residual, cycles = self.converge()
        point = self.measure(t0, cycles, joints, residual)
        frame = self.converged_frame
        assert frame is not None            # converge() sets it before it returns
        try:
            point.cues, point.fused = fixation_cues(frame.left, frame.right, self.model,
                                                    joints, residual)
        except (cv2.error, ValueError) as err:       # a cue failing must not lose the point
            log.warning("depth cues at %.1f/%.1f deg: %s", point.azimuth_deg,
                        point.elevation_deg, err)
            point.fused = {"z_mm": round(point.z_mm, 2), "sigma_mm": None}
        return point

    # ---- exploration ---------------------------------------------------------------------
    def view_azimuths(self) -> list[float]:
        """Pan angles of the views that cover the azimuth range, overlapping a little."""
        cam = self.model.camera
        half = math.degrees(math.atan2(cam.cx, cam.focal_px))
        lo, hi = self.settings.azimuth
        first, last = lo + 0.8 * half, hi - 0.8 * half
        if last <= first:
            return [0.5 * (lo + hi)]
        n = max(1, math.ceil((last - first) / (1.4 * half)))
        return [first + i * (last - first) / n for i in range(n + 1)]

    def look(self, pan_deg: float) -> None:
        """Turn the head for a new view, both cameras verged at the start distance."""
        s = self.settings
        a = symmetric_angles(s.start_distance_mm, self.model.geometry.baseline_mm)
        target = {"pan": pan_deg, "tilt": float(np.mean(s.elevation)),
                  "left_vergence": a, "right_vergence": a}
        if not within_limits(self.model, target):
            raise FixationFailed(f"view at pan {pan_deg:.1f} deg is outside the soft limits")
        self.move_and_settle(target)

    def gaze_candidates(self) -> list[Candidate]:
        s = self.settings
        frame = self.cameras.grab()
        energy, confident = confidence_energy(frame.left, frame.right, s.gaze_level)
        el_lo, el_hi = s.elevation
        m = s.elevation_margin_deg
        return candidates(self.model, self.joints(), energy, confident, s.gaze_level,
                          elevation_range=(el_lo - m, el_hi + m), azimuth_range=s.azimuth,
                          window=s.gaze_window)

    def explore(self) -> ExploreResult:
        """Explore the region; on a driver error or a cancel the axes are stopped first."""
        try:
            return self._explore()
        except (HeadError, Cancelled):
            try:
                self.motion.stop()
            except HeadError as err:
                log.error("could not stop the axes: %s", err)
            raise

    def _explore(self) -> ExploreResult:
        s = self.settings
        result = ExploreResult()
        visited = DepthMap()          # gaze directions tried, measured or not
        t0 = self.clock.monotonic()
        views = self.view_azimuths()
        for index, pan in enumerate(views):
            if self.on_view is not None:
                self.on_view(index, len(views))
            try:
                self.look(pan)
            except (FixationFailed, HeadError) as err:
                if isinstance(err, HeadError) and is_link_error(err):
                    raise                    # not this view: nothing the controller says holds
                result.failures.append({"view_pan_deg": pan, "reason": str(err)})
                continue
            result.views += 1
            for cand in self.gaze_candidates():
                if visited.measured_near(cand.azimuth_deg, cand.elevation_deg) or \
                        result.depth_map.measured_near(cand.azimuth_deg, cand.elevation_deg):
                    continue
                visited.add(cand.azimuth_deg, cand.elevation_deg, 1.0)
                try:
                    point = self.fixate(cand.direction)
                except FixationFailed as err:
                    result.failures.append({"azimuth_deg": round(cand.azimuth_deg, 2),
                                            "elevation_deg": round(cand.elevation_deg, 2),
                                            "reason": str(err)})
                    continue
                result.points.append(point)
                result.depth_map.add(point.azimuth_deg, point.elevation_deg, point.z_mm)
                if self.on_point is not None:
                    self.on_point(point)
                if s.max_points is not None and len(result.points) >= s.max_points:
                    break
            if s.max_points is not None and len(result.points) >= s.max_points:
                break
        if self.on_view is not None:
            self.on_view(len(views), len(views))
        result.cycles = self.cycles
        result.seconds = self.clock.monotonic() - t0
        if result.points:
            result.outcome = f"explored: {len(result.points)} points in {result.views} views"
        elif result.views:
            result.outcome = ("nothing measurable: no gaze point converged "
                              f"({len(result.failures)} tried) in {result.views} views")
        else:
            result.outcome = "no view of the region could be reached"
        return result
