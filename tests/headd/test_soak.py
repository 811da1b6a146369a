"""The soak bench's CI version: one minute of the daemon against the faulty simulator
(replies dropped and corrupted, the cable pulled twice, one controller reset) while
commands arrive over Zenoh."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.mark.soak
@pytest.mark.timeout(300)
def test_one_minute_soak_recovers_every_fault_and_never_passes_a_limit():
    result = subprocess.run([sys.executable, "-m", "headd", "bench", "soak", "--minutes", "1"],
                            capture_output=True, text=True, timeout=280, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-3000:]
    out = json.loads(result.stdout)
    injected = out["faults_injected"]
    assert injected["disconnects"] == 2 and injected["resets"] == 1
    assert injected["dropped"] > 0 and injected["corrupted"] > 0
    assert out["commands"]["sent"] > 20 and out["commands"]["ok"] > 0
    assert out["commands_outside_soft_limits"] == 0
    assert out["positions_outside_soft_limits"] == 0
    assert out["unhandled_exceptions"] == 0, out["unhandled_examples"]
    assert out["recoveries"] >= injected["disconnects"] + injected["resets"]
    assert out["targets"]["every_fault_recovered"], out["recovery"]
    assert out["longest_recovery_s"] < 2.0, out["recovery_s"]          # the bound
    assert out["memory_mb"]["growth"] < 10.0, out["memory_mb"]
    assert out["daemon"]["shutdown_s"] < 2.0


def test_the_soak_counts_every_absolute_move_it_is_sent_and_those_beyond_the_limits():
    """By the dialect's one grammar: a move per axis on one line, lower case too; a line
    the controller refuses as a whole moves nothing and is not counted."""
    from headd.bench import _WatchedPmacServer
    from headd.drivers import pmac
    from headd.drivers.model import KIEL
    from headd.sim.clock import SimClock
    from headd.sim.mechanics import SimHead

    server = _WatchedPmacServer(SimHead(KIEL, SimClock()))
    pan, left = KIEL.axes["pan"], KIEL.axes["left_vergence"]
    beyond = pmac.format_number(left.to_counts(left.max_deg + 1.0))
    inside = pmac.format_number(pan.to_counts(10.0))
    server.execute(f"#{pan.motor}J={inside} #{left.motor}j={beyond}".encode())
    server.execute(f"#{left.motor}J={beyond} junk".encode())       # ERR003: refused whole
    server.execute(f"#{left.motor}J:{beyond}".encode())            # relative: not counted
    assert server.moves == 2
    assert server.moves_outside_limits == [f"left_vergence {left.max_deg + 1.0:.4f} deg"]
