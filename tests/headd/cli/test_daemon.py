"""``headd run`` and its clients, run as a user would."""

from __future__ import annotations

from tests.conftest import headd


def test_run_once_explores_and_prints_the_depth_table(tmp_path):
    from tests.conftest import free_port
    cfg = tmp_path / "small.toml"
    cfg.write_text(f'[zenoh]\nlisten = ["tcp/127.0.0.1:{free_port()}"]\n'
                   '[daemon]\nazimuth = [-16.0, -6.0]\n')
    result = headd("run", "--once", "--config", str(cfg), timeout=240)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    assert lines[0].split()[:3] == ["azimuth", "elev", "Z"]
    rows = [line for line in lines[1:-1] if line.strip()]
    assert rows and all(-17 <= float(r.split()[0]) <= -5 for r in rows)
    assert "explored:" in lines[-1]


def test_a_client_without_a_daemon_fails_in_one_line():
    from tests.conftest import free_port
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    result = headd("status", "--connect", endpoint, timeout=60)
    assert result.returncode == 1 and result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and f"cannot reach the daemon at {endpoint}" in lines[0]


def test_fixate_refuses_a_non_finite_direction_before_connecting():
    result = headd("fixate", "nan", "0", "--connect", "tcp/127.0.0.1:1")
    assert result.returncode == 2 and "not a finite number" in result.stderr
