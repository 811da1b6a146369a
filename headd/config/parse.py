"""From a TOML document to a :class:`Config`: each key against its section's field, the
head model from its preset, then the rules between keys (:mod:`headd.config.checks`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from headd.config.checks import (
    check_axis_limits,
    check_calibration,
    check_daemon_timing,
    check_motion,
    check_motors,
    check_region,
    check_replay,
    check_ros2_router,
    check_sim,
    check_zenoh_access,
    resolve_cameras,
    resolve_ros2,
)
from headd.config.errors import ConfigError
from headd.config.fields import check_value, section_values, settings_of
from headd.config.files import read_toml
from headd.config.sections import (
    SECTIONS,
    CalibrationSection,
    CamerasSection,
    Config,
    DaemonSection,
    HeadSection,
    MotionSection,
    ReplaySection,
    Ros2Section,
    SimSection,
    ZenohSection,
    axis_settings,
)
from headd.drivers.model import AXIS_NAMES, HEAD_SHAPES, AxisSpec, HeadModel, head_model


def default_config() -> Config:
    """The built-in default: the simulated Kiel head."""
    return parse_config({}, source="built-in default")


def load_config(path: str | Path | None) -> Config:
    """Read and validate ``path``, or return the built-in default for ``None``."""
    if path is None:
        return default_config()
    return parse_config(read_toml(path), source=str(Path(path)))


def parse_config(data: dict[str, Any], source: str = "<config>") -> Config:
    """Validate a parsed TOML document and build the typed configuration."""
    known = set(SECTIONS) | {"axes"}
    for section in data:
        if section not in known:
            raise ConfigError(f"unknown section [{section}]; allowed sections: "
                              f"{', '.join(sorted(known))}", key=section, source=source)
    values = {name: section_values(data, name, settings_of(cls), source)
              for name, cls in SECTIONS.items()}
    preset = head_model(values["head"]["model"])
    # An alias is shown by the name it has.
    head = HeadSection(**{**values["head"], "model": preset.name})
    model = _head_model(preset, values, data.get("axes", {}), source,
                        HEAD_SHAPES[head.shape])
    motion = MotionSection(**values["motion"])
    check_motion(motion, model, source)
    daemon = DaemonSection(**values["daemon"])
    check_region(daemon, source)
    cameras = resolve_cameras(CamerasSection(**values["cameras"]), motion, model, source)
    zenoh = ZenohSection(**values["zenoh"])
    check_zenoh_access(zenoh, source)
    check_daemon_timing(daemon, motion, source)
    calibration = CalibrationSection(**values["calibration"])
    check_calibration(calibration, model, source)
    ros2 = resolve_ros2(Ros2Section(**values["ros2"]), head, cameras, source)
    check_ros2_router(ros2, zenoh, source)
    replay = ReplaySection(**values["replay"])
    check_replay(replay, motion, source)
    sim = SimSection(**values["sim"])
    check_sim(sim, motion, source)
    return Config(head=head, motion=motion, model=model, source=source, zenoh=zenoh,
                  daemon=daemon, cameras=cameras, sim=sim,
                  calibration=calibration, ros2=ros2, replay=replay)


def with_endpoints(config: Config, *, listen: Sequence[str] | None = None,
                   connect: Sequence[str] | None = None) -> Config:
    """``config`` with zenoh.listen or zenoh.connect replaced by endpoints given on the
    command line (``headd run --listen``, ``--connect``), each checked as the file's are,
    then with the file's other zenoh keys (a users file allows no connect)."""
    settings = settings_of(ZenohSection)
    changes: dict[str, tuple[str, ...]] = {}
    for key, given in (("listen", listen), ("connect", connect)):
        if given is None:
            continue
        s = settings[key]
        if s.max_items is not None and len(given) > s.max_items:
            raise ConfigError(f"--{key} given {len(given)} times: allowed is at most "
                              f"{s.max_items}", key=f"zenoh.{key}")
        changes[key] = tuple(check_value(f"--{key}", value, s.item_setting(), "")
                             for value in given)
    if not changes:
        return config
    zenoh = replace(config.zenoh, **changes)
    source = f"{config.source} with {' and '.join(f'--{k}' for k in changes)}"
    check_zenoh_access(zenoh, source)
    check_ros2_router(config.ros2, zenoh, source)
    return replace(config, zenoh=zenoh)


def with_calibration(config: Config, path: str | None) -> Config:
    """``config`` with calibration.file replaced by a file given on the command line
    (``--calibration FILE``), checked as the config's own is (the file itself by the
    assembly, :func:`headd.backends.check_assembly`)."""
    if path is None:
        return config
    calibration = CalibrationSection(file=path)
    check_calibration(calibration, config.model, f"{config.source} with --calibration")
    return replace(config, calibration=calibration)


def _given(values: dict[str, Any]) -> dict[str, Any]:
    """The keys a file gave: None is the preset's value."""
    return {k: v for k, v in values.items() if v is not None}


def _head_model(preset: HeadModel, values: dict[str, Any], axes_raw: Any,
                source: str, present: tuple[str, ...]) -> HeadModel:
    """The preset, cut to the ``present`` axes (head.shape), with the file's [axes.*],
    [geometry] and [camera] applied."""
    if not isinstance(axes_raw, dict):
        raise ConfigError("axes must be a table of [axes.<name>] tables", key="axes",
                          source=source)
    for name in axes_raw:
        if name not in AXIS_NAMES:
            raise ConfigError(f"unknown axis [axes.{name}]; axes are {', '.join(AXIS_NAMES)}",
                              key=f"axes.{name}", source=source)
        if name not in present:
            raise ConfigError(f"[axes.{name}] is given, but a {values['head']['shape']} head "
                              f"has no {name} (its axes: {', '.join(present)}; head.shape)",
                              key=f"axes.{name}", source=source)
    axes: dict[str, AxisSpec] = {}
    for name in present:
        over = (section_values(axes_raw, name, axis_settings(name), source, f"axes.{name}")
                if name in axes_raw else {})
        axes[name] = replace(preset.axes[name], **_given(over))
        check_axis_limits(name, axes[name], source)
    check_motors(axes, source)
    return replace(preset, axes=axes,
                   geometry=replace(preset.geometry, **_given(values["geometry"])),
                   camera=replace(preset.camera, **_given(values["camera"])))
