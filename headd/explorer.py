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
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import cv2
import numpy as np

from headd.config import DaemonSection

# Cancelled and FixationFailed are the loop's; the explorer's callers take them from here too.
from headd.control import (
    Cancelled,
    Candidate,
    FixationFailed,
    LoopCycle,
    LoopResult,
    LoopSettings,
    VergenceLoop,
    candidates,
    check_cancel,
    saccade,
)
from headd.depth import DepthMap, fixation_direction, symmetric_angles, triangulate
from headd.depth.cues import fixation_cues
from headd.drivers.clock import Clock
from headd.drivers.errors import FaultError, HeadError, HeadTimeoutError, LimitError, is_link_error
from headd.drivers.interface import MotionController, StereoCamera, check_soft_limit
from headd.drivers.model import HeadModel
from headd.vision import confidence_energy, patch_similarity
from headd.vision.surface import centre_surface

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ExploreSettings(LoopSettings):
    """An exploration's settings: its vergence loop's (:class:`LoopSettings`), and these."""

    azimuth: tuple[float, float] = DaemonSection().azimuth      # the daemon's default region
    elevation: tuple[float, float] = DaemonSection().elevation
    min_similarity: float = 0.45        # least centre half-patch correlation at convergence
    surface_check: bool = True          # a small object before a wall fails it: off there
    surface_check_px: int = 24          # radius of the one-surface check at convergence
    surface_spread_px: float = 0.35     # 90 % of it within this of a plane
    gaze_level: int = 2                 # the confidence map's level (128x120 at 512x480)
    gaze_window: int = 3                # its local maxima: strict in this neighbourhood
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
    # Every cue's estimate and sigma at this fixation, and their fusion (docs/messages.md,
    # depth-point).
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


class Explorer:
    """Runs fixations and explorations on one head. ``truth`` (simulation only) gives the
    true distance of the point on the right camera's axis; ``on_point`` and
    ``on_cycle`` let a caller publish as the exploration goes."""

    def __init__(self, motion: MotionController, cameras: StereoCamera, model: HeadModel,
                 clock: Clock, settings: ExploreSettings = ExploreSettings(), *,
                 truth: Callable[[dict[str, float]], float | None] | None = None,
                 on_point: Callable[[DepthPoint], None] | None = None,
                 on_cycle: Callable[[LoopCycle], None] | None = None,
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
        self.cycles = 0                 # vergence cycles since the exploration began

    # ---- one fixation --------------------------------------------------------------------
    def joints(self) -> dict[str, float]:
        """All four joints as read (an axis the head has not at its fixed angle)."""
        return self.model.joints({n: s.position_deg
                                  for n, s in self.motion.read_state().items()})

    def check_cancel(self) -> None:
        check_cancel(self.cancel)

    def move_and_settle(self, targets: dict[str, float]) -> None:
        """Move and wait in position; a fault or a timeout makes this gaze point fail,
        a cancel stops the wait at once. Only the axes the head has move (a plan's
        others are at their fixed angles: :func:`within_limits`)."""
        self.check_cancel()
        targets = self.model.present(targets)
        self.motion.move(targets)
        try:
            self.motion.wait_in_position(list(targets), timeout_s=self.settings.settle_timeout_s,
                                         poll_s=self.settings.cycle_s / 4,
                                         check=self.check_cancel)
        except (FaultError, HeadTimeoutError) as err:
            raise FixationFailed(str(err)) from err

    def vergence_loop(self) -> VergenceLoop:
        """The vergence loop on this head, with the settings in force (a daemon changes
        them between explorations)."""
        return VergenceLoop(self.motion, self.cameras, self.model, self.clock, self.settings,
                            on_cycle=self._cycle, cancel=self.cancel)

    def _cycle(self, cycle: LoopCycle) -> None:
        self.cycles += 1
        if self.on_cycle is not None:
            self.on_cycle(cycle)

    def converge(self, start_level: int | None = None) -> LoopResult:
        """The vergence loop (from ``start_level``, when the cameras are known to be nearly
        verged already), then the one-surface check of the converged pair, which refines
        the residual Dc. Raises FixationFailed."""
        result = self.vergence_loop().run(start_level)
        if not self.settings.surface_check:
            return result
        return replace(result, residual_px=self.check_surface(result.frame.left,
                                                               result.frame.right))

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
        surface = centre_surface(left, right, s.surface_check_px)
        if surface is None:
            raise FixationFailed("too little measured around the fixation point")
        if surface.spread_px > s.surface_spread_px:
            raise FixationFailed(f"depth edge at the fixation point: the disparity around it "
                                 f"departs from a plane by {surface.spread_px:.2f} px")
        return surface.disparity_px

    def measure(self, t0: float, cycles: int, joints: dict[str, float],
                residual_px: float) -> DepthPoint:
        """Depth by eq. 9 from the encoder angles, the left angle corrected by the residual
        disparity still measured at convergence."""
        f = self.model.camera.focal_px
        full = self.model.joints(joints)        # a fixed mount's pan and tilt: 0
        left = full["left_vergence"] + math.degrees(math.atan2(residual_px, f))
        fix = triangulate(left, full["right_vergence"], self.model.geometry.baseline_mm)
        if fix is None:
            raise FixationFailed("the optical axes do not meet in front of the head")
        az, el = fixation_direction(fix, full["pan"], full["tilt"])
        return DepthPoint(az, el, fix.z_mm, fix.gamma_deg, cycles, self.clock.monotonic() - t0,
                          residual_px, joints, self.truth(joints) if self.truth else None)

    def fixate(self, direction: np.ndarray) -> DepthPoint:
        """Saccade the right camera onto ``direction``, verge, and measure."""
        t0 = self.clock.monotonic()
        plan = saccade(self.model, self.joints(), direction)
        if plan is None:
            raise FixationFailed("no saccade to it within the soft limits")
        self.move_and_settle(plan)
        fixation = self.converge()
        point = self.measure(t0, fixation.cycles, fixation.joints, fixation.residual_px)
        frame = fixation.frame                # what the cues measure on
        try:
            point.cues, point.fused = fixation_cues(frame.left, frame.right, self.model,
                                                    fixation.joints, fixation.residual_px)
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
        # A head without pan and tilt looks where its mount points.
        target = self.model.present({"pan": pan_deg, "tilt": float(np.mean(s.elevation)),
                                     "left_vergence": a, "right_vergence": a})
        try:
            for name, deg in target.items():
                check_soft_limit(self.model.axes[name], deg)
        except LimitError as err:
            raise FixationFailed(f"view at pan {pan_deg:g} deg: {err}") from None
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
        self.cycles = 0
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
        log.info("exploring azimuth %g..%g deg, elevation %g..%g deg: %d views", *s.azimuth,
                 *s.elevation, len(views))
        for index, pan in enumerate(views):
            if self.on_view is not None:
                self.on_view(index, len(views))
            view = f"view {index + 1}/{len(views)} (pan {pan:.1f} deg)"
            try:
                self.look(pan)
            except (FixationFailed, HeadError) as err:
                if isinstance(err, HeadError) and is_link_error(err):
                    raise                    # not this view: nothing the controller says holds
                result.failures.append({"view_pan_deg": pan, "reason": str(err)})
                log.info("%s not reached: %s", view, err)
                continue
            result.views += 1
            before = len(result.points), len(result.failures)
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
                    log.info("no point at %.1f/%.1f deg: %s", cand.azimuth_deg,
                             cand.elevation_deg, err)
                    continue
                log.info("point at %.1f/%.1f deg: %.0f mm", point.azimuth_deg,
                         point.elevation_deg, point.z_mm)
                result.points.append(point)
                result.depth_map.add(point.azimuth_deg, point.elevation_deg, point.z_mm)
                if self.on_point is not None:
                    self.on_point(point)
                if s.max_points is not None and len(result.points) >= s.max_points:
                    break
            log.info("%s: %d points, %d failed", view, len(result.points) - before[0],
                     len(result.failures) - before[1])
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
