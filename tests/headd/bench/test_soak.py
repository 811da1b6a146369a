"""The soak bench's CI version: one minute of the daemon against the misbehaving simulator
(replies dropped and corrupted; one period of each fault kind: err 13, 3, 11 and 12,
beyond, stale, silent, a reset, the cable pulled twice) while commands arrive over Zenoh
from an operator, a viewer's commands must not run, oversized payloads arrive and the
signals the daemon ignores are sent to it."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from tests.conftest import ROOT

KINDS = {"err 13", "err 3", "err 11", "err 12", "beyond", "stale", "silent", "reset",
         "disconnect"}


@pytest.mark.soak
@pytest.mark.timeout(300)
def test_one_minute_soak_recovers_every_fault_and_never_passes_a_limit(tmp_path):
    # Its temporary files (the users file, the pty's link) in a directory of the test's:
    # none is left behind.
    result = subprocess.run([sys.executable, "-m", "headd", "bench", "soak", "--minutes", "1"],
                            capture_output=True, text=True, timeout=280, cwd=ROOT,
                            env={**os.environ, "TMPDIR": str(tmp_path)})
    assert result.returncode == 0, result.stderr[-3000:]
    assert list(tmp_path.iterdir()) == []
    out = json.loads(result.stdout)
    assert out["ended_early"] is None
    injected = out["faults_injected"]
    assert injected["disconnects"] == 2 and injected["resets"] == 1
    assert injected["dropped"] > 0 and injected["corrupted"] > 0
    assert injected["refused"] > 0 and injected["stale"] > 0 and injected["silenced"] > 0
    periods = out["fault_periods"]
    assert set(periods) == KINDS, periods
    for kind, row in periods.items():
        assert row["noticed"] == row["recovered"] == row["recovered_within_2_s"] \
            == row["periods"] >= 1, (kind, row)
        assert row["longest_end_to_idle_s"] <= 2.0, (kind, row)
    assert out["commands"]["sent"] > 20 and out["commands"]["ok"] > 0
    assert out["commands_outside_soft_limits"] == 0
    assert out["positions_outside_soft_limits"] == 0
    published = out["published"]
    assert published["state_samples"] > 100 and published["in_fault"] > 0
    assert published["positions_outside_soft_limits"] == 0, published["examples"]
    assert out["unhandled_exceptions"] == 0, out["unhandled_examples"]
    assert out["recoveries"] >= sum(row["periods"] for row in periods.values())
    viewer = out["non_operator"]
    assert viewer["exact"] > 0 and viewer["wildcard"] > 0
    assert viewer["ran"] == viewer["answered"] == 0, viewer
    for label, row in out["oversized_payloads"].items():
        assert row["sent"] > 0 and row["ok"] == row["error"] == 0, (label, row)
    sent = out["signals"]["sent"]
    assert {"SIGUSR1", "SIGUSR2", "SIGALRM", "SIGRTMIN"} <= set(sent) and min(sent.values()) > 0
    assert out["signals"]["status_after"] == "idle"
    assert out["memory_mb"]["growth"] < 10.0, out["memory_mb"]
    assert out["daemon"]["shutdown_s"] < 2.0
    assert all(out["targets"].values()), out["targets"]


def test_the_soak_counts_every_absolute_move_it_is_sent_and_those_beyond_the_limits():
    """By the dialect's one grammar: a move per axis on one line, lower case too; a line
    the controller refuses as a whole moves nothing and is not counted."""
    from headd.bench.soak import WatchedPmacServer
    from headd.drivers import pmac
    from headd.drivers.model import KIEL
    from headd.sim.clock import SimClock
    from headd.sim.mechanics import SimHead

    server = WatchedPmacServer(SimHead(KIEL, SimClock()))
    pan, left = KIEL.axes["pan"], KIEL.axes["left_vergence"]
    beyond = pmac.format_number(left.to_counts(left.max_deg + 1.0))
    inside = pmac.format_number(pan.to_counts(10.0))
    server.execute(f"#{pan.motor}J={inside} #{left.motor}j={beyond}".encode())
    server.execute(f"#{left.motor}J={beyond} junk".encode())       # ERR003: refused whole
    server.execute(f"#{left.motor}J:{beyond}".encode())            # relative: not counted
    assert server.moves == 2
    assert server.moves_outside_limits == [f"left_vergence {left.max_deg + 1.0:.4f} deg"]
