"""Config validation: every error names the key, the value and what is allowed."""

from __future__ import annotations

import tomllib

import pytest

from headd.config import ConfigError, default_config, load_config, parse_config, to_toml


def test_built_in_default_is_the_simulated_kiel_head():
    config = default_config()
    assert config.motion.backend == "sim"
    assert config.model.name == "kiel"
    assert config.model.geometry.baseline_mm == 250.0
    assert set(config.model.axes) == {"pan", "tilt", "left_vergence", "right_vergence"}


def test_show_round_trips_through_toml():
    config = parse_config({"head": {"name": "bench", "model": "seed001"},
                           "axes": {"pan": {"max_deg": 45.0}}})
    text = to_toml(config.to_dict())
    again = parse_config(tomllib.loads(text))
    assert again.to_dict() == config.to_dict()
    assert again.model.axes["pan"].max_deg == 45.0
    assert again.model.geometry.optical_offset_mm == pytest.approx(24.15)


def test_file_overrides_only_what_it_names(tmp_path):
    path = tmp_path / "head.toml"
    path.write_text('[motion]\nbackend = "trc"\nport = "/dev/ttyUSB0"\nbaudrate = 38400\n'
                    '[axes.tilt]\nmin_deg = -20\n')
    config = load_config(path)
    assert config.motion.baudrate == 38400 and config.motion.timeout_s == 0.5
    assert config.model.axes["tilt"].min_deg == -20.0
    assert config.model.axes["tilt"].max_deg == 45.0


@pytest.mark.parametrize("data,key,words", [
    ({"motoin": {}}, "motoin", ["unknown section [motoin]", "motion"]),
    ({"motion": {"backnd": "trc"}}, "motion.backnd", ["unknown key motion.backnd", "backend"]),
    ({"motion": {"backend": "canbus"}}, "motion.backend", ['"canbus"', '"trc"', '"sim"']),
    ({"motion": {"baudrate": 12345}}, "motion.baudrate", ["12345", "115200"]),
    ({"motion": {"baudrate": "fast"}}, "motion.baudrate", ['"fast"', "one of"]),
    ({"motion": {"timeout_s": 0}}, "motion.timeout_s", ["= 0", "(0, 60]"]),
    ({"motion": {"timeout_s": True}}, "motion.timeout_s", ["true", "a number"]),
    ({"motion": {"backend": "trc"}}, "motion.port", ["trc backend needs a serial"]),
    ({"head": {"name": "my head"}}, "head.name", ['"my head"', "matching"]),
    ({"head": {"model": "icub"}}, "head.model", ['"icub"', '"kiel"', '"seed001"']),
    ({"axes": {"roll": {}}}, "axes.roll", ["unknown axis", "pan"]),
    ({"axes": {"pan": {"speed": 3}}}, "axes.pan.speed", ["unknown key", "speed_deg_s"]),
    ({"axes": {"pan": {"min_deg": 10, "max_deg": 5}}}, "axes.pan.min_deg", ["not below"]),
    ({"axes": {"pan": {"speed_deg_s": -1}}}, "axes.pan.speed_deg_s", ["-1", "(0, 3600]"]),
    ({"axes": {"tilt": {"motor": 1}}}, "axes.pan.motor", ["also the motor of tilt"]),
    ({"geometry": {"baseline_mm": float("nan")}}, "geometry.baseline_mm", ["nan"]),
    ({"motion": 3}, "motion", ["must be a table"]),
    ({"daemon": {"stall_limit_s": 0}}, "daemon.stall_limit_s", ["= 0", "(0, 60]"]),
    ({"motion": {"backend": "trc", "port": "/dev/ttyS0", "timeout_s": 2.0},
      "daemon": {"stall_limit_s": 3.0}}, "daemon.stall_limit_s",
     ["below 8 s", "motion.timeout_s", "stalled"]),
    ({"daemon": {"reconnect_initial_s": 5.0, "reconnect_max_s": 1.0}},
     "daemon.reconnect_initial_s", ["above daemon.reconnect_max_s = 1"]),
    ({"zenoh": {"operators": "alice"}}, "zenoh.operators", ['"alice"', "a list"]),
    ({"motion": {"backend": "modbus"}}, "motion.port", ["modbus backend needs a serial"]),
    ({"motion": {"backend": "modbus", "transport": "tcp"}}, "motion.port",
     ["needs host:port", "127.0.0.1:502"]),
    ({"motion": {"backend": "modbus", "transport": "tcp", "port": "/dev/ttyUSB0"}},
     "motion.port", ['"/dev/ttyUSB0"', "host:port"]),
    ({"motion": {"transport": "udp"}}, "motion.transport", ['"udp"', '"rtu"', '"tcp"']),
    ({"motion": {"parity": "X"}}, "motion.parity", ['"X"', '"E"']),
    ({"motion": {"backend": "trc", "port": "/dev/ttyS0"}, "axes": {"pan": {"motor": 40}}},
     "axes.pan.motor", ["motors are 1-32"]),
    ({"axes": {"pan": {"motor": 248}}}, "axes.pan.motor", ["248", "[1, 247]"]),
    ({"cameras": {"backend": "v4l2", "right": "/dev/video1"}}, "cameras.left",
     ["v4l2 backend needs both cameras"]),
    ({"cameras": {"backend": "v4l2", "left": "/dev/video0", "right": "/dev/video0"}},
     "cameras.right", ["also cameras.left"]),
    ({"cameras": {"fourcc": "MJPEG"}}, "cameras.fourcc", ['"MJPEG"', "matching"]),
    ({"cameras": {"fps": 0}}, "cameras.fps", ["(0, 1000]"]),
])
def test_invalid_config_names_key_value_and_allowed(data, key, words):
    with pytest.raises(ConfigError) as err:
        parse_config(data, source="head.toml")
    assert err.value.key == key
    text = str(err.value)
    assert text.startswith("head.toml: ")
    for word in words:
        assert word in text


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read config file"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[motion\nbackend = 'trc'\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)


def test_example_configs_are_valid():
    import pathlib
    configs = sorted((pathlib.Path(__file__).resolve().parents[2] / "configs").glob("*.toml"))
    assert configs
    for path in configs:
        config = load_config(path)
        assert config.motion.backend != "sim"          # examples are for real heads
        assert config.cameras.backend in ("v4l2", "none")
    assert {load_config(p).motion.backend for p in configs} == {"trc", "modbus"}


def test_hardware_builds_the_configured_backends_unopened():
    from drivers.modbus import ModbusController
    from drivers.v4l2 import V4l2StereoCamera
    from headd.hardware import make_cameras, make_motion

    config = parse_config({"head": {"model": "seed001"},
                           "motion": {"backend": "modbus", "transport": "tcp",
                                      "port": "127.0.0.1:1502", "timeout_s": 0.2},
                           "cameras": {"backend": "v4l2", "left": "/dev/video0",
                                       "right": "/dev/video2", "fourcc": "YUYV"}})
    motion = make_motion(config)
    assert isinstance(motion, ModbusController) and not motion.is_open
    assert (motion.transport, motion.port, motion.timeout_s) == ("tcp", "127.0.0.1:1502", 0.2)
    cameras = make_cameras(config, motion)
    assert isinstance(cameras, V4l2StereoCamera)
    assert (cameras.width, cameras.height, cameras.fourcc) == (400, 300, "YUYV")
    assert cameras.paths == {"left": "/dev/video0", "right": "/dev/video2"}


@pytest.mark.parametrize("backend,extra", [("sim", {}), ("trc", {"port": "/dev/ttyS0"}),
                                           ("modbus", {"port": "/dev/ttyUSB0"})])
def test_the_position_margin_reaches_every_backend(backend, extra):
    from headd.hardware import make_motion

    assert default_config().motion.position_margin_deg == 5.0
    config = parse_config({"motion": {"backend": backend, "position_margin_deg": 2.5, **extra},
                           "cameras": {"backend": "none"}})
    assert config.to_dict()["motion"]["position_margin_deg"] == 2.5
    assert make_motion(config).position_margin_deg == 2.5
    for bad in (-1.0, 91.0, "3"):
        with pytest.raises(ConfigError, match=r"motion\.position_margin_deg = .*\[0, 90\]"):
            parse_config({"motion": {"position_margin_deg": bad}})
