"""Experiments that reproduce the papers' figures on the simulated head."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from headd.control import GAIN_PRESETS, LoopCycle, LoopSettings, VergenceLoop, VergenceStep
from headd.depth import symmetric_angles
from headd.simrig import SimRig


@dataclass(frozen=True)
class StepSettings:
    distance_mm: float = 2000.0
    offset_px: float = 100.0        # the left camera starts off by this much disparity
    cycles: int = 30
    cycle_s: float = 0.04
    seed: int = 0
    unit: int = 0                   # the simulated unit (0: the ideal head)
    calibration: str | None = None  # the cameras' calibration file (None: nominal cameras)


def true_centre_disparity(rig: SimRig, t: float | None = None) -> float:
    """The disparity (x_left - x_right, px) of the scene point the right camera sees at the
    image centre (on its axis, for the ideal head) at clock time ``t`` (default: now):
    what the vergence loop must bring to zero, from the simulation's true state."""
    joints = rig.true_joints() if t is None else rig.head.joint_angles_at(t)
    return rig.cameras.true_centre_disparity(joints)


def step_response_run(preset: str, noise: float, settings: StepSettings = StepSettings()
                      ) -> dict[str, Any]:
    """Fig. 8 in the closed loop: the right camera fixates a textured plane, the left one
    starts ``offset_px`` off; the vergence loop runs ``cycles`` corrections (and the
    measurement after the last), Dc measured times 1 + U(-noise, noise) when noisy, the
    left axis's trapezoidal motion taking the time it takes. The true Dc of each cycle
    comes from the simulation, for the scoring only."""
    gains = GAIN_PRESETS[preset]
    # The cameras through the calibration file, when one is given (checked against the
    # built-in simulator's head); the axes as the encoders read them.
    with SimRig.build("plane", plane_distance_mm=settings.distance_mm,
                      seed=settings.seed, unit=settings.unit,
                      calibration=settings.calibration) as rig:
        f = rig.model.camera.focal_px
        a = symmetric_angles(settings.distance_mm, rig.model.geometry.baseline_mm)
        start_left = a - math.degrees(math.atan2(settings.offset_px, f))
        rig.motion.move({"pan": 0.0, "tilt": 0.0, "left_vergence": start_left,
                         "right_vergence": a})
        rig.motion.wait_in_position(timeout_s=10.0)
        rng = np.random.default_rng(settings.seed)
        true_dc: list[float] = []
        steps: list[VergenceStep] = []

        def observe(cycle: LoopCycle) -> None:
            steps.append(cycle.step)
            # The axes as the pair saw them, at its exposure.
            true_dc.append(true_centre_disparity(rig, cycle.exposure_s))

        def disturb(dc: float) -> float:
            return dc * (1.0 + rng.uniform(-noise, noise))

        cameras = rig.assembled.cameras
        loop = VergenceLoop(rig.motion, cameras, rig.model, rig.clock,
                            LoopSettings(gains=gains, cycle_s=settings.cycle_s),
                            on_cycle=observe, disturb=disturb if noise else None)
        result = loop.run(cycles=settings.cycles + 1)
    # Cycle k (from 0) measured after k corrections.
    converged_at = None if result.converged_at is None else result.converged_at - 1

    def first(limit: float) -> int | None:
        return next((k for k, d in enumerate(true_dc) if abs(d) < limit), None)

    def seconds(k: int | None) -> float | None:
        return None if k is None else round(k * settings.cycle_s, 3)

    half = first(0.5)
    near = first(0.05 * settings.offset_px)
    return {
        "preset": preset, "noise": noise,
        "gains": {"kp": gains.kp, "kd": gains.kd},
        "cycles_to_half_px": half, "seconds_to_half_px": seconds(half),
        "cycles_to_5_percent": near, "seconds_to_5_percent": seconds(near),
        "cycles_to_converged": converged_at, "seconds_to_converged": seconds(converged_at),
        "true_dc_px": [round(float(d), 3) for d in true_dc],
        "measured_dc_px": [None if st.dc_px is None else round(float(st.dc_px), 3)
                           for st in steps],
        "levels": [st.level for st in steps],
    }


def step_response(settings: StepSettings = StepSettings()) -> dict[str, Any]:
    runs = [step_response_run(preset, noise, settings)
            for preset in ("paper", "fast") for noise in (0.0, 0.33)]
    return {"experiment": "step-response", "distance_mm": settings.distance_mm,
            "offset_px": settings.offset_px, "cycle_s": settings.cycle_s,
            "unit": settings.unit, "runs": runs}
