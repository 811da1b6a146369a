"""The calibration file is written whole or not at all: a write that fails part way (a
full disk, here a file size limit in a real process) leaves the previous file as it
was and no temporary file beside it."""

from __future__ import annotations

import hashlib
import resource
import signal
import subprocess
import sys

from tests.conftest import ROOT
from tests.headd.calibration.test_interrupt import calibration_file

WRITE = """
import sys
from dataclasses import replace
from headd.calibration.errors import CalibrationError
from headd.calibration.file import read_calibration, write_calibration
cal = read_calibration(sys.argv[1])
try:
    write_calibration(sys.argv[1], replace(cal, date="2027-01-01T00:00:00+00:00"))
except CalibrationError as err:
    sys.exit(str(err))
"""


def limited_file_size() -> None:
    """The child's files may grow to 1 KiB: a write past it fails with EFBIG, as on a
    disk that is full (SIGXFSZ ignored, so the write fails rather than the process)."""
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (1024, 1024))


def test_a_write_that_fails_part_way_leaves_the_previous_file_whole(tmp_path):
    good = calibration_file(tmp_path)
    before = good.read_bytes()
    assert len(before) > 1024                          # larger than the child may write
    result = subprocess.run([sys.executable, "-c", WRITE, str(good)], cwd=ROOT,
                            capture_output=True, text=True, timeout=60,
                            preexec_fn=limited_file_size)
    assert result.returncode == 1, result.stderr
    assert f"cannot write {good}: File too large" in result.stderr
    assert hashlib.sha256(good.read_bytes()).digest() == hashlib.sha256(before).digest()
    assert sorted(p.name for p in tmp_path.iterdir()) == [good.name]   # no temporary left
