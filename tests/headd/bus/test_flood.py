"""The flood bench's short version: ``headd run`` on the simulator, a process of its own,
flooded with 10 MB commands from ten sessions at once."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.conftest import ROOT


@pytest.mark.timeout(240)
def test_a_flood_of_oversized_commands_leaves_the_daemon_small_and_answering():
    result = subprocess.run([sys.executable, "-m", "headd", "bench", "flood", "--clients", "10",
                             "--queries", "2", "--mb", "10", "--timeout", "2",
                             "--settle-seconds", "1", "--idle-seconds", "2"],
                            capture_output=True, text=True, timeout=220, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-3000:]
    out = json.loads(result.stdout)
    rss = out["rss_mb"]
    # Before the limits, 20 such queries held about 200 MB in the daemon: allow a quarter.
    assert rss["peak"] - rss["baseline"] < 50.0, rss
    assert out["replies"]["ok"] == 0 and out["replies"]["sessions_refused"] == 0
    # Dropped before they are held whole: no reply at all (an error reply would mean the
    # daemon took in the 10 MB to refuse it).
    assert out["replies"]["error"] == 0 and out["replies"]["no_reply"] == 10 * 2, out["replies"]
    assert out["status_after"] is True                 # and a normal status is answered
    assert out["daemon_log"]["tracebacks"] == 0
    assert out["daemon_exit"] == 0
