"""The one assembly: a config becomes a head — motion, cameras, model, clock.

Every user of a head gets it here: the daemon, ``headd explore`` (on a scene or a
replay), the experiments (through :class:`headd.simrig.SimRig`), ``headd sim`` and the
calibration procedures, which are handed a head rather than building one. The parts come
from the backend table (:mod:`headd.backends`); the assembly adds what they share: the
clock the config asks for, the cameras calibrated by the config's file, and, with a head
calibration in that file, the axes and the model in the calibration's true angles.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from headd.backends import check_assembly, make_cameras, make_motion
from headd.drivers.clock import WALL_CLOCK, Clock
from headd.drivers.interface import MotionController, StereoCamera
from headd.drivers.model import HeadModel

Truth = Callable[[dict[str, float]], float | None]


@dataclass
class Head:
    """An assembled head. ``motion`` is the controller in its encoders' readings (homing,
    stops and the published state are in those); ``aiming`` the same axes in the head
    calibration's true angles, what fixations aim with, and ``model`` the model in those
    angles (both as ``motion`` and the config's model without a head calibration).
    ``truth``: on the simulator, the true distance of what a fixation at given joints
    centres (None on a real head)."""

    motion: MotionController
    cameras: StereoCamera | None
    model: HeadModel
    aiming: MotionController
    clock: Clock
    truth: Truth | None = None
    _opened: list[Any] = field(default_factory=list, repr=False)

    def open(self, *, motion: bool = True, cameras: bool = True) -> Head:
        """Open the controller (unless ``motion`` is false: a real head's line left free
        while only its cameras are used), then the cameras (unless ``cameras`` is false:
        opened by a later call, once the axes are homed); a part already opened is not
        opened again. On a failure what was opened is closed again."""
        wanted = [part for part, want in ((self.motion, motion), (self.cameras, cameras))
                  if want and part is not None and part not in self._opened]
        try:
            for part in wanted:
                part.open()
                self._opened.append(part)
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        """Close what :meth:`open` opened, the cameras first; safe twice."""
        while self._opened:
            self._opened.pop().close()

    def __enter__(self) -> Head:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def head_clock(config: Any) -> Clock:
    """The clock the config asks for: ``[sim] time = "fast"`` puts the in-process
    simulator on simulated time that runs at the wall clock's pace and leaps over the
    waits (:class:`headd.sim.clock.FastClock`: the head moves as fast as the CPU
    computes, and computing takes the time it takes); everything else runs on the wall
    clock."""
    if config.sim.time != "fast" or config.motion.backend != "sim":
        return WALL_CLOCK                 # the config refuses "fast" for another backend
    from headd.sim.clock import FastClock

    return FastClock()


def shared_clock(config: Any, motion: MotionController | None = None) -> Clock:
    """The clock of a head whose threads share it (the daemon's): ``motion``'s, when given,
    or the config's (:func:`head_clock`); a lockstep clock, which only one thread may
    drive, is refused."""
    clock = motion.clock if motion is not None else head_clock(config)
    if clock is not WALL_CLOCK and not hasattr(clock, "join"):
        raise ValueError("the daemon's threads share its clock: a lockstep clock is for one "
                         'thread; give a controller on the wall clock or on [sim] time = '
                         '"fast"')
    return clock


def assemble(config: Any, *, motion: MotionController | None = None,
             cameras: StereoCamera | None = None, clock: Clock | None = None,
             calibrated: bool = True) -> Head:
    """The head ``config`` describes, constructed, not opened. ``motion`` and
    ``cameras``, when given, are used instead of those the config names (the simulated
    rigs of the experiments, the soak bench's driver on a pty); ``clock``, when given,
    is the one the config's motion is made on (the head's clock is its motion's);
    ``calibrated`` false: the raw frames, to calibrate from (the head's own calibration
    is not applied either). A replay's frames were remapped when they were recorded:
    only the kinematics of the config's file apply to it. The config's names and its
    calibration file are checked first (:func:`headd.backends.check_assembly`)."""
    check_assembly(config)
    if motion is None:
        motion = make_motion(config, clock or head_clock(config))
    clock = motion.clock                  # a replay's is its recording's
    replay = config.cameras.backend == "replay"
    if cameras is None:
        cameras = make_cameras(config, motion, clock, calibrated=calibrated and not replay)
    elif calibrated and not replay:
        from headd.calibration.camera import calibrated as calibrate

        cameras = calibrate(cameras, config)
    truth = getattr(cameras, "truth", None)
    if not calibrated or cameras is None:
        return Head(motion, cameras, config.model, motion, clock, truth)
    from headd.calibration.motion import with_kinematics

    aiming, model, truth = with_kinematics(_calibration_of(config, cameras, replay),
                                           motion, config.model, truth)
    return Head(motion, cameras, model, aiming, clock, truth)


def open_head(config: Any, *, motion_open: bool = True, **parts: Any) -> Head:
    """:func:`assemble`'s head, opened (:meth:`Head.open`)."""
    return assemble(config, **parts).open(motion=motion_open)


def _calibration_of(config: Any, cameras: StereoCamera, replay: bool) -> Any:
    """What carries the head calibration: the calibrated cameras, or for a replay the
    config's file itself."""
    if not replay or not config.calibration.file:
        return cameras
    from types import SimpleNamespace

    from headd.calibration.camera import load_calibration

    cam = config.model.camera
    return SimpleNamespace(calibration=load_calibration(
        config.calibration.file, config.head.name, config.model.name,
        (cam.width, cam.height)))
