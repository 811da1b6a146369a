"""An output that cannot be written (a reader that has gone, a full disk) ends a command at
once, without a traceback."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Iterator
from typing import Any

import pytest

from tests.conftest import ROOT


# ---- output that cannot be written: a reader that has gone, a full disk --------------------
def _headd_into(stdout: str, *args: str, timeout: float = 30.0) -> tuple[int, str]:
    """``headd ARGS`` with its output into a pipe whose reader has gone (``"closed"``) or
    into ``/dev/full``; the exit code and stderr. Killed if it does not end in time."""
    if stdout == "closed":
        target: Any = subprocess.PIPE
    else:
        target = open(stdout, "w")
    proc = subprocess.Popen([sys.executable, "-m", "headd", *args], stdout=target,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT)
    if stdout == "closed":
        proc.stdout.close()                   # the reader goes before anything is written
    else:
        target.close()
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
        raise AssertionError(f"headd {' '.join(args)} did not end: {err[-2000:]}") from None
    return proc.returncode, err


def _assert_output_failure(stdout: str, code: int, err: str, command: str) -> None:
    if stdout == "closed":                        # the reader has gone: nothing to say
        assert code == 141 and err == "", err
    else:
        assert code == 1, err
        assert err.splitlines() == [f"headd {command}: cannot write the output: No space "
                                    "left on device"], err


@pytest.mark.parametrize("stdout", ["closed", "/dev/full"])
def test_config_show_into_a_gone_reader_or_a_full_disk_ends_without_a_traceback(stdout):
    code, err = _headd_into(stdout, "config", "show")
    _assert_output_failure(stdout, code, err, "config show")


@pytest.fixture(scope="module")
def serving_daemon() -> Iterator[str]:
    from tests.conftest import free_port
    from tests.headd.bus.test_bus import start_daemon

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    d, thread = start_daemon([endpoint])
    yield endpoint
    d.shutdown()
    thread.join(timeout=10)


@pytest.mark.parametrize("stdout", ["closed", "/dev/full"])
def test_status_into_a_gone_reader_or_a_full_disk_ends_without_a_traceback(stdout,
                                                                           serving_daemon):
    code, err = _headd_into(stdout, "status", "--connect", serving_daemon)
    _assert_output_failure(stdout, code, err, "status")


@pytest.mark.parametrize("stdout", ["closed", "/dev/full"])
def test_watch_into_a_gone_reader_or_a_full_disk_ends_at_once(stdout, serving_daemon):
    t0 = time.monotonic()
    code, err = _headd_into(stdout, "watch", "--count", "3", "--connect", serving_daemon,
                            timeout=15.0)
    _assert_output_failure(stdout, code, err, "watch")
    assert time.monotonic() - t0 < 15.0
