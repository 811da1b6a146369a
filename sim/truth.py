"""What ``headd sim truth --unit N`` prints: a unit's truth (:mod:`headd.sim.unit`) and
what a view of the unit measures of it, its optical zeros and baseline (through
:mod:`headd.sim.true_kinematics`). Like the unit's truth, read outside the simulator by
``headd sim truth`` alone (tests/headd/test_layout.py checks it).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from headd.drivers.model import AXIS_NAMES, HeadModel
from headd.sim.true_kinematics import true_camera_poses
from headd.sim.unit import CameraTruth, UnitTruth


def _camera_json(c: CameraTruth) -> dict[str, Any]:
    p = c.photometry
    return {"fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy, "dist": list(c.dist),
            "mount_deg": dict(zip(("roll", "pitch", "yaw"), c.mount_deg, strict=True)),
            "centre_offset_mm": dict(zip(("lateral", "vertical", "axial"), c.centre_offset_mm,
                                         strict=True)),
            "photometry": {"gain": p.gain, "offset_grey": p.offset_grey, "gamma": p.gamma,
                           "vignetting": p.vignetting},
            "noise_sigma_grey": c.noise_sigma}


def optical_zero_offsets(unit: UnitTruth) -> dict[str, float]:
    """Each axis's encoder reading at its zero as a measurement sees it: for a vergence,
    where its camera's optical axis is square to the tilt axis (its mounting yaw is
    added to the platform's zero: no view of anything tells the two apart); pan and tilt
    as ``zero_offsets_deg``."""
    offsets = {name: unit.zero_offset(name) for name in AXIS_NAMES}
    offsets["left_vergence"] -= unit.left.mount_deg[2]
    offsets["right_vergence"] += unit.right.mount_deg[2]
    return offsets


def optical_baseline_mm(unit: UnitTruth, model: HeadModel) -> float:
    """The distance between the optical centres with both optical axes parallel (at
    :func:`optical_zero_offsets`): the baseline a view of anything measures."""
    offsets = optical_zero_offsets(unit)
    true = {name: offsets[name] - unit.zero_offset(name) for name in AXIS_NAMES}
    left, right = true_camera_poses(model, unit, true)
    return float(np.linalg.norm(right.centre - left.centre))


def truth_json(unit: UnitTruth, model: HeadModel, fps: float) -> dict[str, Any]:
    """What ``headd sim truth`` prints (docs/simulator.md gives every key)."""
    return {
        "unit": unit.number, "head_model": model.name,
        "image_size_px": [unit.width, unit.height],
        "left": _camera_json(unit.left), "right": _camera_json(unit.right),
        "baseline_mm": unit.baseline_mm,
        "zero_offsets_deg": {name: unit.zero_offset(name) for name in AXIS_NAMES},
        "optical_zero_offsets_deg": optical_zero_offsets(unit),
        "optical_baseline_mm": optical_baseline_mm(unit, model),
        "tilt_axis_offset_mm": dict(zip(("up", "forward"), unit.tilt_axis_offset_mm,
                                        strict=True)),
        "pan_axis_lean_deg": dict(zip(("forward", "right"), unit.pan_axis_lean_deg,
                                      strict=True)),
        "exposure_s": unit.exposure_s,
        "fps": fps,
        "latency_frames": unit.latency_frames,
        "latency_s": unit.latency_frames / fps,
    }
