"""/diagnostics' statuses of the daemon's health (issue 31, item 5): a fault is an
error of the controller and the mode, an exchange that failed a warning, dropped pairs
a warning of each camera, and a camera's rate is of the pairs between two reports."""

from __future__ import annotations

from headd.ros2.diagnostics import ERROR, OK, WARN, Diagnostics, Health

CONTROLLER = {"backend": "trc", "model": "PMAC", "version": "1.17F", "port": "/dev/ttyS0"}


def cameras(pairs: int, dropped: int) -> dict:
    return {"backend": "v4l2", "pairs": pairs, "dropped": dropped, "skew_s": 0.004,
            "max_skew_s": 0.04, "controls": None}


def by_name(statuses) -> dict:
    return {name.split(": ")[1]: (level, message, hardware, values)
            for level, name, message, hardware, values in statuses}


def test_a_healthy_head_then_a_fault_and_dropped_pairs():
    d = Diagnostics("headd/kiel")
    first = by_name(d.statuses(Health(10.0, "idle", controller=CONTROLLER,
                                      recovery={"link_faults": 0},
                                      cameras=cameras(100, 0), sides=("left", "right"))))
    assert sorted(first) == ["controller", "left camera", "mode", "right camera"]
    assert first["controller"][:3] == (OK, "link up", "trc /dev/ttyS0")
    assert first["controller"][3]["link_faults"] == "0"
    assert first["mode"][:2] == (OK, "idle")
    fault = {"reason": "serial link /dev/ttyS0 lost: write failed", "since": 5.0, "attempts": 2}
    second = by_name(d.statuses(Health(12.0, "fault", fault=fault, controller=CONTROLLER,
                                       cameras=cameras(150, 3), sides=("left", "right"))))
    assert second["controller"][:2] == (ERROR, "fault: serial link /dev/ttyS0 lost: write "
                                               "failed")
    assert second["mode"][0] == ERROR and second["mode"][3]["attempts"] == "2"
    for side in ("left camera", "right camera"):
        level, message, _, values = second[side]
        assert level == WARN and message.startswith("3 pairs dropped since the last report")
        assert values["rate_hz"] == "25.00"            # 50 pairs in 2 s
        assert values["dropped"] == "3"


def test_a_failed_exchange_warns_and_no_cameras_no_camera_status():
    d = Diagnostics("headd/kiel")
    statuses = by_name(d.statuses(Health(1.0, "moving", link_suspect="timeout",
                                         controller=CONTROLLER)))
    assert sorted(statuses) == ["controller", "mode"]
    assert statuses["controller"][:2] == (WARN, "an exchange failed: timeout")
