"""What the calibrate commands tell: progress on stderr (a transient status line that a
terminal rewrites in place), a short summary a person reads on stdout (or the JSON with
``--json``), and the verdict line last (:mod:`headd.calibration.verdict`)."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from typing import Any, TextIO

from headd.drivers.model import AXIS_NAMES, SIDES

PREFIX = "headd calibrate: "


class Progress:
    """Lines on stderr; :meth:`status` lines rewritten in place on a terminal (and
    printed as lines elsewhere: a log keeps them all)."""

    def __init__(self, stream: TextIO | None = None) -> None:
        self._stream = stream
        self._open = False          # a status line is on the terminal, unended

    @property
    def stream(self) -> TextIO:
        return self._stream or sys.stderr      # sys.stderr as it is when written to

    @property
    def tty(self) -> bool:
        return bool(getattr(self.stream, "isatty", lambda: False)())

    def __call__(self, text: str) -> None:
        self.end_status()
        print(f"{PREFIX}{text}", file=self.stream, flush=True)

    def status(self, text: str) -> None:
        if not self.tty:
            self(text)
            return
        self.stream.write(f"\r\x1b[K{PREFIX}{text}")
        self.stream.flush()
        self._open = True

    def end_status(self) -> None:
        """End a status line left on the terminal (before anything else is written)."""
        if self._open:
            self.stream.write("\n")
            self._open = False


def every_nth(say: Callable[[str], None], every: int, total: int) -> Callable[[str], None]:
    """``say`` for every ``every``-th line and the ``total``-th, the others dropped."""
    count = 0

    def thinned(text: str) -> None:
        nonlocal count
        count += 1
        if count % every == 0 or count == total:
            say(text)
    return thinned


def camera_identity(config: Any, unit: int | None) -> str:
    """The cameras a calibration is made on, as the calibration file records them:
    the simulator's unit, or the config's camera devices ("" where there is no telling)."""
    if unit is not None:
        return f"simulated unit {unit}"
    cameras = config.cameras
    if cameras.backend == "sim":
        return f"simulated unit {config.sim.unit}"
    if cameras.backend == "v4l2":
        return f"v4l2 cameras {cameras.left} and {cameras.right}"
    return ""


def _std(value: float | None) -> str:
    return "" if value is None else f" ± {value:.2f}"


def cameras_text(summary: dict) -> list[str]:
    """``headd calibrate cameras``'s summary for a person, a few lines."""
    lines = []
    coverage = summary.get("coverage", {})
    for side in SIDES:
        fit, std = summary[side], summary[side]["std_errors_px"]
        cov = coverage.get(side)
        where = (f", coverage {100 * cov['fraction']:.0f} % "
                 f"({sum(map(sum, cov['cells']))}/{len(cov['cells']) ** 2} cells)"
                 if cov else "")
        lines.append(f"{side:5s} RMS {fit['rms_px']:.3f} px, fx {fit['fx']:.2f} fy "
                     f"{fit['fy']:.2f} cx {fit['cx']:.2f}{_std(std['cx'])} cy "
                     f"{fit['cy']:.2f}{_std(std['cy'])} px, k1 {fit['dist'][0]:+.4f}, "
                     f"{fit['views']} views{where}")
    st = summary["stereo"]
    rot = max(abs(v) for v in st["rotation_deg"])
    lines.append(f"pair  RMS {st['rms_px']:.3f} px, baseline {st['baseline_mm']:.2f} mm, "
                 f"rotation up to {rot:.2f} deg, {st['views']} views (of {summary['views']})")
    return lines + _written(summary)


def head_text(summary: dict) -> list[str]:
    """``headd calibrate head``'s summary for a person, a few lines."""
    std = summary["std_errors"]
    zeros = ", ".join(f"{a} {summary['zero_offsets_deg'][a]:+.3f} ± "
                      f"{std[f'zero_offsets_deg.{a}']:.3f}" for a in AXIS_NAMES)
    lines = [f"zero offsets (deg): {zeros}",
             f"baseline {summary['baseline_mm']:.2f} ± {std['baseline_mm']:.2f} mm, "
             f"residual {summary['residual_px']:.3f} px over {summary['views']} poses"]
    for side in SIDES:
        m = summary[side]
        lines.append(f"{side:5s} mounting roll {m['roll_deg']:+.2f} pitch "
                     f"{m['pitch_deg']:+.2f} deg")
    return lines + _written(summary)


def check_text(result: dict) -> list[str]:
    """``headd calibrate check``'s result for a person."""
    return [f"corners {result['residual_px']:.3f} px from where the calibration puts them "
            f"(left {result['left_rms_px']:.3f}, right {result['right_rms_px']:.3f}; limit "
            f"{result['limit_px']:.2f} px) over {result['poses']} poses"]


def _written(summary: dict) -> list[str]:
    lines = []
    if "out" in summary:
        made_on = summary.get("cameras")
        lines.append(f"wrote {summary['out']}" + (f" (made on {made_on})" if made_on else ""))
    if "coverage_png" in summary:
        lines.append(f"coverage image {summary['coverage_png']}")
    if "camera_info" in summary:
        lines.append(f"camera_info {' '.join(summary['camera_info'])}")
    return lines


def report(summary: dict, lines: list[str], verdict: Any, as_json: bool,
           progress: Progress) -> None:
    """The summary on stdout (JSON, or ``lines`` for a person) and the verdict line last:
    on stdout for a person, on stderr beside the JSON (which carries it too)."""
    summary["verdict"] = verdict.to_json()
    progress.end_status()
    if as_json:
        print(json.dumps(summary, indent=2))
        progress(verdict.line())
        return
    print("\n".join([*lines, verdict.line()]), flush=True)
