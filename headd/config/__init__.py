"""The daemon's configuration: TOML, validated before anything is opened.

A file is given explicitly or the built-in default (the simulator) is used;
nothing is merged from the environment. Keys a file leaves out take their
defaults — for the axes, geometry and camera, those of the chosen head model
preset — and ``headd config show`` prints the result in full. Every error names
the key, the value and what is allowed.

Each key is defined once, as a field of its section's dataclass
(:mod:`headd.config.sections`, with the machinery of :mod:`headd.config.fields`):
validation, ``headd config show`` and ``docs/config.md`` (``headd config doc``,
:mod:`headd.config.doc`) are made from those fields.
"""

from headd.config.errors import ConfigError
from headd.config.fields import Setting, settings_of
from headd.config.files import MAX_FILE_BYTES, read_secret, read_text_file, read_users
from headd.config.parse import (
    default_config,
    load_config,
    parse_config,
    with_calibration,
    with_endpoints,
)
from headd.config.sections import (
                                   SECTIONS,
                                   AxisSection,
                                   CalibrationSection,
                                   CameraSection,
                                   CamerasSection,
                                   Config,
                                   DaemonSection,
                                   GeometrySection,
                                   HeadSection,
                                   MotionSection,
                                   ReplaySection,
                                   Ros2Section,
                                   SimSection,
                                   ZenohSection,
)
from headd.config.toml import to_toml

__all__ = ["MAX_FILE_BYTES", "SECTIONS", "AxisSection", "CalibrationSection", "CameraSection",
           "CamerasSection", "Config", "ConfigError", "DaemonSection", "GeometrySection",
           "HeadSection", "MotionSection", "ReplaySection", "Ros2Section", "Setting",
           "SimSection", "ZenohSection",
           "default_config", "load_config", "parse_config", "read_secret", "read_text_file",
           "read_users", "settings_of", "to_toml", "with_calibration", "with_endpoints"]
