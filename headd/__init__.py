"""headd: driver and controller daemon for an active stereo head."""

__version__ = "0.1.0"
