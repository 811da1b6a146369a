"""The calibration file: TOML, written by ``headd calibrate cameras --out`` and read by
everything that uses the cameras (``[calibration] file``, ``--calibration``). Its tables
are documented in docs/calibration.md."""

from __future__ import annotations

import math
import os
import tempfile
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from headd.calibration.board import Board
from headd.calibration.errors import CalibrationError
from headd.calibration.headfit import PARAMETERS, HeadFit
from headd.calibration.solve import Calibration, CameraFit, StereoFit
from headd.config.files import bad_byte, read_text_file
from headd.config.toml import to_toml
from headd.drivers.kinematics import CameraMount, Kinematics
from headd.drivers.model import AXIS_NAMES

FORMAT = 1
TABLE = "camera_calibration"     # what the file is of: not a config table's name
HEAD_TABLE = "head_calibration"  # headd calibrate head's; files without it are read too


def _floats(a: np.ndarray) -> list:
    return np.asarray(a, float).tolist()


def calibration_toml(cal: Calibration) -> str:
    """The file's text."""
    def camera(fit: CameraFit) -> dict[str, Any]:
        return {"K": _floats(fit.K), "dist": _floats(fit.dist), "rms_px": float(fit.rms_px),
                "views": fit.views}

    data = {
        TABLE: {"format": FORMAT, "head": cal.head, "model": cal.model,
                        "date": cal.date, "image_width": cal.image_size[0],
                        "image_height": cal.image_size[1], "views": cal.views},
        "board": {"columns": cal.board.columns, "rows": cal.board.rows,
                  "square_mm": float(cal.board.square_mm)},
        "left": camera(cal.left), "right": camera(cal.right),
        "stereo": {"R": _floats(cal.stereo.R), "T_mm": _floats(cal.stereo.T),
                   "rms_px": float(cal.stereo.rms_px), "views": cal.stereo.views},
    }
    if cal.cameras:
        data[TABLE]["cameras"] = cal.cameras
    if cal.kinematics is not None:
        data[HEAD_TABLE] = head_table(cal.kinematics)
    return ("# headd camera calibration (docs/calibration.md): x_right = R x_left + T\n"
            + to_toml(data))


def head_table(fit: HeadFit) -> dict[str, Any]:
    k = fit.kinematics
    table: dict[str, Any] = {
        "date": fit.date, "views": fit.views, "board_distance_mm": float(fit.board_distance_mm),
        "residual_px": fit.residual_px, "baseline_mm": fit.baseline_mm,
        "baseline_std_mm": fit.baseline_std_mm, "pan_lean_deg": [float(v) for v in k.pan_lean_deg]}
    for side, mount in (("left", k.left), ("right", k.right)):
        table[f"{side}_mount_deg"] = [float(mount.roll_deg), float(mount.pitch_deg)]
        table[f"{side}_pivot_mm"] = [float(v) for v in mount.pivot_mm]
        table[f"{side}_centre_mm"] = [float(v) for v in mount.centre_mm]
    table["zero_offsets_deg"] = {a: float(k.zero_offsets_deg[a]) for a in AXIS_NAMES}
    table["std_errors"] = dict(fit.std_errors)
    return table


def write_calibration(path: str | Path, cal: Calibration) -> None:
    """Write the file whole or not at all: a temporary file beside it, renamed."""
    target = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent or ".")
    except OSError as err:
        raise CalibrationError(f"cannot write {path}: {err.strerror or err}") from None
    try:
        with os.fdopen(fd, "w") as f:
            f.write(calibration_toml(cal))
        os.replace(tmp, target)
    except OSError as err:
        os.unlink(tmp)
        raise CalibrationError(f"cannot write {path}: {err.strerror or err}") from None


class _Reader:
    """Typed access to the parsed file; every problem one CalibrationError naming it."""

    def __init__(self, data: dict[str, Any], source: str) -> None:
        self.data, self.source = data, source

    def fail(self, text: str) -> CalibrationError:
        return CalibrationError(f"calibration file {self.source}: {text}")

    def get(self, table: str, key: str, kind: type | tuple[type, ...]) -> Any:
        body = self.data.get(table)
        if not isinstance(body, dict):
            raise self.fail(f"no [{table}] table")
        value = body.get(key)
        if value is None:
            raise self.fail(f"no {table}.{key}")
        if not isinstance(value, kind) or isinstance(value, bool):
            raise self.fail(f"{table}.{key} = {value!r} is of the wrong type")
        return value

    def number(self, table: str, key: str, positive: bool = False) -> float:
        value = float(self.get(table, key, (int, float)))
        if not math.isfinite(value) or (positive and value <= 0):
            raise self.fail(f"{table}.{key} = {value!r} is not a "
                            f"{'positive' if positive else 'finite'} number")
        return value

    def array(self, table: str, key: str, shape: tuple[int, ...]) -> np.ndarray:
        raw = self.get(table, key, list)
        wrong = self.fail(f"{table}.{key} is not {'x'.join(map(str, shape))} finite numbers")
        try:
            a = np.array(raw, dtype=float)
        except (ValueError, TypeError):
            raise wrong from None
        if a.shape != shape or not np.isfinite(a).all():
            raise wrong
        return a

    def camera(self, side: str) -> CameraFit:
        K = self.array(side, "K", (3, 3))
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise self.fail(f"{side}.K has a focal length that is not positive")
        return CameraFit(K, self.array(side, "dist", (5,)), self.number(side, "rms_px"),
                         int(self.number(side, "views")))


def _read_head_fit(r: _Reader) -> HeadFit:
    t = HEAD_TABLE
    zeros = r.get(t, "zero_offsets_deg", dict)
    sub = _Reader({"zero": zeros, "std": r.get(t, "std_errors", dict)}, r.source)
    offsets = {a: sub.number("zero", a) for a in AXIS_NAMES}
    mounts = []
    for side in ("left", "right"):
        roll, pitch = r.array(t, f"{side}_mount_deg", (2,))
        pivot = tuple(float(v) for v in r.array(t, f"{side}_pivot_mm", (3,)))
        centre = tuple(float(v) for v in r.array(t, f"{side}_centre_mm", (2,)))
        mounts.append(CameraMount(float(roll), float(pitch), pivot, centre))  # type: ignore[arg-type]
    lean = r.array(t, "pan_lean_deg", (2,))
    k = Kinematics(offsets, (float(lean[0]), float(lean[1])), mounts[0], mounts[1])
    std = {name: sub.number("std", name) for name, _ in PARAMETERS}
    # Files of the first head calibrations have no baseline_std_mm: 0.03 mm, 0.01 % of
    # depth, which their depth then leaves out.
    baseline_std = (r.number(t, "baseline_std_mm") if "baseline_std_mm" in r.data[t]
                    else 0.0)
    if baseline_std < 0:
        raise r.fail(f"{t}.baseline_std_mm = {baseline_std!r} is negative")
    return HeadFit(k, r.number(t, "residual_px"), std, r.number(t, "baseline_mm", True),
                   baseline_std, int(r.number(t, "views", True)), 0,
                   board_distance_mm=r.number(t, "board_distance_mm", True),
                   date=r.get(t, "date", str))


def read_calibration(path: str | Path) -> Calibration:
    """The calibration in ``path``, or a CalibrationError naming what is wrong with it."""
    source = str(path)
    try:
        data = tomllib.loads(read_text_file(path))
    except OSError as err:
        raise CalibrationError(f"cannot read calibration file {source}: "
                               f"{err.strerror or err}") from None
    except UnicodeDecodeError as err:
        raise CalibrationError(f"calibration file {source}: not UTF-8 text "
                               f"({bad_byte(err)})") from None
    except tomllib.TOMLDecodeError as err:
        raise CalibrationError(f"calibration file {source}: not valid TOML: {err}") from None
    r = _Reader(data, source)
    if r.get(TABLE, "format", int) != FORMAT:
        raise r.fail(f"{TABLE}.format is not {FORMAT}")
    size = (int(r.number(TABLE, "image_width", True)), int(r.number(TABLE, "image_height", True)))
    board = Board(int(r.number("board", "columns", True)), int(r.number("board", "rows", True)),
                  r.number("board", "square_mm", True))
    R = r.array("stereo", "R", (3, 3))
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6):
        raise r.fail("stereo.R is not a rotation")
    stereo = StereoFit(R, r.array("stereo", "T_mm", (3,)), r.number("stereo", "rms_px"),
                       int(r.number("stereo", "views")))
    return Calibration(size, board, r.camera("left"), r.camera("right"), stereo,
                       int(r.number(TABLE, "views")), head=r.get(TABLE, "head", str),
                       model=r.get(TABLE, "model", str), date=r.get(TABLE, "date", str),
                       kinematics=_read_head_fit(r) if HEAD_TABLE in data else None,
                       # Files from before it was recorded, and of saved images, lack it.
                       cameras=(r.get(TABLE, "cameras", str) if "cameras" in data[TABLE]
                                else ""))


def check_fits(cal: Calibration, source: str, head: str, model: str,
               size: tuple[int, int]) -> None:
    """A CalibrationError when ``cal`` was made for another head, head model or image
    size than the one it is to be used on."""
    for what, theirs, ours in (("head", cal.head, head), ("head model", cal.model, model)):
        if theirs != ours:
            raise CalibrationError(f"calibration file {source} is of {what} {theirs!r}, "
                                   f"this is {what} {ours!r}")
    if tuple(cal.image_size) != tuple(size):
        w, h = cal.image_size
        raise CalibrationError(f"calibration file {source} is for images of {w}x{h}, the "
                               f"cameras give {size[0]}x{size[1]}")


def check_cameras(cal: Calibration, source: str, cameras: str) -> str | None:
    """A CalibrationError when ``cal`` was made on other cameras than ``cameras`` (both
    named); when it does not say which it was made on, what is assumed (else None)."""
    if not cal.cameras:
        return (f"calibration file {source} does not record the cameras it was made on "
                f"(saved images, or written before headd recorded them): taken to be of "
                f"{cameras}")
    if cal.cameras != cameras:
        raise CalibrationError(f"calibration file {source} was made on the cameras of "
                               f"{cal.cameras}, this head's are those of {cameras}: "
                               f"calibrate these cameras first (headd calibrate cameras)")
    return None
