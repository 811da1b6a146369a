"""The one error of a calibration: bad input (no pairs, no board, mismatched images, a
file of another head), said in one line. A :class:`~headd.config.ConfigError`, so that the
command line and the daemon's config loading report it as they report a bad file."""

from __future__ import annotations

from headd.config.errors import ConfigError


class CalibrationError(ConfigError):
    """A calibration that cannot be made or used; the message says why, in one line."""
