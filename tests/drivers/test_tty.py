"""The serial drivers import where there is no termios (not a POSIX system), and open a
port as before where there is."""

from __future__ import annotations

import subprocess
import sys

import pytest

# termios made unimportable after pyserial has loaded its own POSIX backend, as on a
# system that has none: an unguarded `import termios` then fails.
_WITHOUT_TERMIOS = """
import importlib, sys
import serial
sys.modules["termios"] = None
module = importlib.import_module(sys.argv[1])
print("imported", module.__name__)
"""


def _import_without_termios(module: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", _WITHOUT_TERMIOS, module],
                          capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("module", ["headd.drivers.modbus", "headd.drivers.trc"])
def test_the_driver_imports_without_termios(module):
    result = _import_without_termios(module)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["imported", module]


def test_without_termios_the_tty_errors_are_pyserials_and_the_os():
    code = _WITHOUT_TERMIOS + (
        "import serial\nassert module.TTY_ERRORS == (serial.SerialException, OSError)\n")
    result = subprocess.run([sys.executable, "-c", code, "headd.drivers.tty"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr


def test_with_termios_its_error_is_one_the_drivers_catch():
    import termios

    from headd.drivers.tty import TTY_ERRORS

    assert termios.error in TTY_ERRORS
