"""What opening or using a serial port can raise, for the drivers that catch it."""

from __future__ import annotations

import serial

try:
    import termios
    # pyserial lets termios.error (not an OSError) through, e.g. from tcflush on a tty
    # whose other end has gone (a pulled USB adapter, a closed pty).
    TTY_ERRORS: tuple[type[BaseException], ...] = (serial.SerialException, OSError,
                                                   termios.error)
except ImportError:                  # not a POSIX system
    TTY_ERRORS = (serial.SerialException, OSError)
