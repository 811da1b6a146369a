"""The backends, by name, and how a validated config becomes an (unopened) driver.

The table lives here, where both the drivers and the simulator are known (after
python-can's ``can.interfaces`` table): ``headd.drivers`` never names the simulator, and
the config holds a backend's (or a simulated scene's) name as a string, which
:func:`check_names` checks against the table before anything is built.
A backend's module is imported only when it is asked for, so a robot without pymodbus
still runs a serial head; a missing dependency becomes a :class:`NotAvailableError`
naming the package to install.
"""

from __future__ import annotations

import importlib
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from headd.config import SECTIONS, Config, settings_of
from headd.config.fields import check_value
from headd.drivers.clock import WALL_CLOCK, Clock
from headd.drivers.errors import NotAvailableError, NotConfiguredError
from headd.drivers.interface import MotionController, StereoCamera

if TYPE_CHECKING:
    from headd.drivers.pmac import PmacDialect

MOTION_BACKENDS: dict[str, tuple[str, str]] = {
    "trc": ("headd.drivers.trc", "TrcController"),
    "modbus": ("headd.drivers.modbus", "ModbusController"),
    "sim": ("headd.sim.backend", "SimController"),
    "replay": ("headd.ros2.replay", "ReplayController"),
}

CAMERA_BACKENDS: dict[str, tuple[str, str]] = {
    "v4l2": ("headd.drivers.v4l2", "V4l2StereoCamera"),
    "sim": ("headd.sim.backend", "SimStereoCamera"),
    "replay": ("headd.ros2.replay", "ReplayStereoCamera"),
}

_PACKAGE_OF_MODULE = {"serial": "pyserial", "pymodbus": "pymodbus", "cv2": "opencv-python-headless"}


def _load(table: dict[str, tuple[str, str]], kind: str, name: str) -> type:
    try:
        module_name, class_name = table[name]
    except KeyError:
        raise NotConfiguredError(f"unknown {kind} backend {name!r}; "
                                 f"allowed: {', '.join(sorted(table))}") from None
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        missing = (err.name or "").split(".")[0]
        package = _PACKAGE_OF_MODULE.get(missing, missing)
        raise NotAvailableError(f"{kind} backend {name!r} needs the Python package "
                                f"{package!r}, which is not installed") from err
    return getattr(module, class_name)


def motion_backend(name: str) -> type:
    """The class of motion backend ``name``."""
    return _load(MOTION_BACKENDS, "motion", name)


def camera_backend(name: str) -> type:
    """The class of camera backend ``name``."""
    return _load(CAMERA_BACKENDS, "camera", name)


def assembly_names() -> dict[str, tuple[str, ...]]:
    """The names each key of the config that names an entry of a table may take: the
    backends of the tables above, the simulator's scenes and their textures."""
    from headd.sim.names import SCENES, TEXTURE_SETS

    return {"motion.backend": tuple(MOTION_BACKENDS),
            "cameras.backend": (*CAMERA_BACKENDS, "none"),
            "cameras.scene": SCENES, "sim.textures": TEXTURE_SETS}


def check_names(config: Config) -> None:
    """Each of those names in ``config`` is one its table registers, else a ConfigError
    naming the key, the value and the names allowed, in the config's own words."""
    for key, names in assembly_names().items():
        table, name = key.split(".")
        setting = replace(settings_of(SECTIONS[table])[name], choices=names)
        check_value(key, getattr(config.section(table), name), setting, config.source)


def check_assembly(config: Config) -> None:
    """What a config must pass before a head is assembled from it (``headd config check``
    and ``headd run`` check it first): its names (:func:`check_names`), and its calibration
    file, which reads and is of this head, head model and image size."""
    check_names(config)
    if config.calibration.file:
        from headd.calibration.camera import load_calibration

        cam = config.model.camera
        load_calibration(config.calibration.file, config.head.name, config.model.name,
                         (cam.width, cam.height))


def make_motion(config: Config, clock: Clock = WALL_CLOCK) -> MotionController:
    """The configured motion controller, constructed, not yet opened (its config's names
    checked first: :func:`check_names`)."""
    check_names(config)
    m = config.motion
    options: dict[str, Any] = {
        "sim": {"unit": config.sim.unit, "faults": config.sim.faults},
        "trc": {"port": m.port, "baudrate": m.baudrate, "timeout_s": m.timeout_s,
                "retries": m.retries},
        "modbus": {"port": m.port, "transport": m.transport, "baudrate": m.baudrate,
                   "parity": m.parity, "timeout_s": m.timeout_s, "retries": m.retries},
        "replay": {"bag": config.replay.bag},
    }[m.backend]
    if m.backend == "trc":
        options["dialect"] = motion_dialect(config)
    return motion_backend(m.backend)(config.model, clock=clock,
                                     position_margin_deg=m.position_margin_deg, **options)


def motion_dialect(config: Config) -> PmacDialect | None:
    """The TRC controller's dialect that motion.dialect names, or None: the built-in."""
    if not config.motion.dialect:
        return None
    from headd.config.files import read_dialect

    return read_dialect(config.motion.dialect, "motion.dialect", config.source)


def make_cameras(config: Config, motion: MotionController, clock: Clock = WALL_CLOCK, *,
                 calibrated: bool = True) -> StereoCamera | None:
    """The configured stereo camera, or None for ``cameras.backend = "none"``: every
    backend's pairs checked for their skew (``cameras.max_skew_s``, :mod:`headd.skew`),
    then calibrated by ``calibration.file`` unless ``calibrated`` is false (the raw
    frames, to calibrate from). Simulated cameras render from the simulated axes of the
    ``sim`` motion backend (and so show its unit), running free at cameras.fps."""
    raw = _make_raw_cameras(config, motion, clock)
    if raw is None:
        return None
    from headd.skew import SkewLimitedCamera

    assert config.cameras.max_skew_s is not None      # derived when the config was read
    checked = SkewLimitedCamera(raw, config.cameras.max_skew_s)
    if not calibrated:
        return checked
    from headd.calibration.camera import calibrated as calibrate

    return calibrate(checked, config)


def _make_raw_cameras(config: Config, motion: MotionController,
                      clock: Clock) -> StereoCamera | None:
    cams = config.cameras
    if cams.backend == "none":
        return None
    if cams.backend == "v4l2":
        cam = config.model.camera
        v4l2 = camera_backend("v4l2")          # first: a missing OpenCV named as such
        from headd.drivers.v4l2_controls import CameraControls

        controls = CameraControls(auto_exposure=cams.auto_exposure, exposure=cams.exposure,
                                  gain=cams.gain, auto_white_balance=cams.auto_white_balance,
                                  white_balance=cams.white_balance)
        return v4l2(cams.left, cams.right, width=cam.width, height=cam.height,
                    fourcc=cams.fourcc, fps=cams.fps, controls=controls, clock=clock)
    if cams.backend == "replay":
        timeline = getattr(motion, "timeline", None)
        if timeline is None:
            raise ValueError("replay cameras need the replay motion backend")
        return camera_backend("replay")(timeline)
    if cams.backend == "sim":
        from headd.sim.scene import build_scene

        head = getattr(motion, "head", None)
        if head is None:
            raise ValueError("simulated cameras need the sim motion backend")
        scene = build_scene(config.cameras.scene, textures=config.sim.textures)
        return camera_backend("sim")(config.model, head, scene,
                                     clock=clock, fps=cams.fps, threaded=clock is WALL_CLOCK,
                                     sides=config.model.camera_sides)
    raise ValueError(f"unknown camera backend {config.cameras.backend!r}")
