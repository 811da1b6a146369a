"""``headd calibrate head --poses FILE`` of a file that is not a poses file: a FIFO, bytes
that are not UTF-8, a file of megabytes: one line naming the file and what is wrong,
at once (a FIFO was waited on for ever, ff fe was a traceback)."""

from __future__ import annotations

import os

import pytest

from tests.conftest import headd
from tests.headd.calibration.test_interrupt import calibration_file


def make_fifo(path):
    os.mkfifo(path)


@pytest.mark.parametrize(("make", "said"), [
    (make_fifo, "it is a FIFO, not a regular file"),
    (lambda p: p.write_bytes(b"\xff\xfe"), "not UTF-8 text (byte 0xff on line 1)"),
    (lambda p: p.write_text("0 0 2 2\n" * 300_000), "it is larger than 1024 KiB (the wrong file?)"),
], ids=["fifo", "utf16-bom", "2-MB"])
def test_a_poses_file_that_is_not_one_is_refused_in_one_line(make, said, tmp_path):
    config = tmp_path / "lab.toml"
    config.write_text('[head]\nname = "lab"\nmodel = "kiel"\n')
    poses = tmp_path / "poses"
    make(poses)
    result = headd("calibrate", "head", "--unit", "0", "--config", str(config),
                   "--calibration", str(calibration_file(tmp_path)), "--poses", str(poses),
                   timeout=30)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip() == f"headd calibrate head: cannot read poses {poses}: {said}"
