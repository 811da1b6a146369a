"""Config validation: every error names the key, the value and what is allowed."""

from __future__ import annotations

import tomllib

import pytest

from headd.config import (ConfigError, default_config, load_config, parse_config,
                          read_secret, to_toml)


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
    ({"motion": {"timeout_s": 0}}, "motion.timeout_s", ["= 0", "[0.01, 60]"]),
    ({"motion": {"timeout_s": True}}, "motion.timeout_s", ["true", "a number"]),
    ({"motion": {"backend": "trc"}}, "motion.port", ["trc backend needs a serial"]),
    ({"head": {"name": "my head"}}, "head.name", ['"my head"', "matching"]),
    ({"head": {"model": "icub"}}, "head.model", ['"icub"', '"kiel"', '"seed001"']),
    ({"axes": {"roll": {}}}, "axes.roll", ["unknown axis", "pan"]),
    ({"axes": {"pan": {"speed": 3}}}, "axes.pan.speed", ["unknown key", "speed_deg_s"]),
    ({"axes": {"pan": {"min_deg": 10, "max_deg": 5}}}, "axes.pan.min_deg", ["not below"]),
    ({"axes": {"tilt": {"min_deg": 10, "max_deg": 10}}}, "axes.tilt.min_deg",
     ["axes.tilt.min_deg = 10 is not below axes.tilt.max_deg = 10"]),
    ({"axes": {"pan": {"speed_deg_s": -1}}}, "axes.pan.speed_deg_s", ["-1", "[1, 3600]"]),
    ({"axes": {"tilt": {"motor": 1}}}, "axes.pan.motor", ["also the motor of tilt"]),
    ({"geometry": {"baseline_mm": float("nan")}}, "geometry.baseline_mm", ["nan"]),
    ({"motion": 3}, "motion", ["must be a table"]),
    ({"daemon": {"stall_limit_s": 0}}, "daemon.stall_limit_s", ["= 0", "[0.25, 60]"]),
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
    ({"cameras": {"fps": 0}}, "cameras.fps", ["[1, 500]"]),
    # Values that passed once and broke the daemon: each has a plausible range now.
    ({"daemon": {"state_rate_hz": 1e-300}}, "daemon.state_rate_hz", ["1e-300", "[0.1, 200]"]),
    ({"daemon": {"stall_limit_s": 1e-9}}, "daemon.stall_limit_s", ["1e-09", "[0.25, 60]"]),
    ({"daemon": {"reconnect_initial_s": 1e-300}}, "daemon.reconnect_initial_s",
     ["[0.01, 60]"]),
    ({"motion": {"timeout_s": 1e-300}}, "motion.timeout_s", ["[0.01, 60]"]),
    ({"head": {"name": "sim\n"}}, "head.name", ['"sim\\n"', "a control character"]),
    ({"head": {"name": "x" * 65}}, "head.name", ["matching [A-Za-z0-9_-]{1,64}"]),
    ({"axes": {"pan": {"min_deg": -360.0}}}, "axes.pan.min_deg", ["-360", "[-180, 180]"]),
    ({"axes": {"tilt": {"max_deg": 100.0}}}, "axes.tilt.max_deg", ["100", "[-90, 90]"]),
    ({"axes": {"left_vergence": {"max_deg": 89.0}}}, "axes.left_vergence.max_deg",
     ["89", "[-60, 60]"]),
    ({"axes": {"right_vergence": {"min_deg": -70.0}}}, "axes.right_vergence.min_deg",
     ["[-60, 60]"]),
    ({"axes": {"pan": {"counts_per_deg": 1e-300}}}, "axes.pan.counts_per_deg",
     ["1e-300", "at least 1 in magnitude"]),
    ({"axes": {"pan": {"counts_per_deg": -0.5}}}, "axes.pan.counts_per_deg",
     ["-0.5", "at least 1 in magnitude"]),
    ({"axes": {"tilt": {"counts_per_deg": 0}}}, "axes.tilt.counts_per_deg", ["= 0"]),
    ({"axes": {"pan": {"speed_deg_s": 1e-300}}}, "axes.pan.speed_deg_s", ["[1, 3600]"]),
    ({"axes": {"pan": {"accel_deg_s2": 0.01}}}, "axes.pan.accel_deg_s2", ["[1, 1e+06]"]),
    ({"geometry": {"baseline_mm": 1e-300}}, "geometry.baseline_mm", ["[10, 2000]"]),
    ({"camera": {"pixel_pitch_mm": 1e-300}}, "camera.pixel_pitch_mm", ["[0.0005, 0.1]"]),
    ({"camera": {"focal_mm": 1e-300}}, "camera.focal_mm", ["[0.5, 500]"]),
    ({"cameras": {"fps": 1e-300}}, "cameras.fps", ["[1, 500]"]),
    ({"motion": {"port": "/dev/tty\x00S0"}}, "motion.port", ["a control character"]),
    ({"motion": {"port": "/dev/" + "x" * 5000}}, "motion.port", ["(5005 characters)"]),
    ({"zenoh": {"operators": ["alice\n"]}, }, "zenoh.operators[0]", ["a control character"]),
    # Zenoh endpoints: the protocol, the host and the port, and how many.
    ({"zenoh": {"listen": ["tcp/127.0.0.1:99999"]}}, "zenoh.listen[0]",
     ['"tcp/127.0.0.1:99999"', "port '99999' is not in 1-65535", "PROTOCOL/HOST:PORT"]),
    ({"zenoh": {"listen": ["tcp/127.0.0.1:0"]}}, "zenoh.listen[0]", ["not in 1-65535"]),
    ({"zenoh": {"listen": ["xyz/1.2.3.4:5"]}}, "zenoh.listen[0]",
     ["protocol 'xyz' is not one of tcp, udp, tls, quic, ws, unixsock-stream"]),
    ({"zenoh": {"connect": ["tcp/127.0.0.1"]}}, "zenoh.connect[0]", ["no HOST:PORT"]),
    ({"zenoh": {"connect": ["tcp/300.1.2.3:7447"]}}, "zenoh.connect[0]",
     ["'300.1.2.3' is not an IPv4 address"]),
    ({"zenoh": {"connect": ["tcp/[::1:7447"]}}, "zenoh.connect[0]", ["not a host name"]),
    ({"zenoh": {"connect": ["tcp/[::g]:7447"]}}, "zenoh.connect[0]", ["not an IPv6 address"]),
    ({"zenoh": {"listen": ["tcp/my_host:7447"]}}, "zenoh.listen[0]", ["not a host name"]),
    ({"zenoh": {"listen": ["127.0.0.1:7447"]}}, "zenoh.listen[0]", ["no PROTOCOL/ in front"]),
    ({"zenoh": {"listen": ["unixsock-stream/relative.sock"]}}, "zenoh.listen[0]",
     ["absolute path"]),
    ({"zenoh": {"listen": ["tcp/127.0.0.1: 7447"]}}, "zenoh.listen[0]", ["not in 1-65535"]),
    ({"zenoh": {"listen": [f"tcp/127.0.0.1:{7000 + i}" for i in range(100_000)]}},
     "zenoh.listen", ["(100000 items)", "at most 16 items"]),
])
def test_invalid_config_names_key_value_and_allowed(data, key, words):
    with pytest.raises(ConfigError) as err:
        parse_config(data, source="head.toml")
    assert err.value.key == key
    text = str(err.value)
    assert text.startswith("head.toml: ")
    for word in words:
        assert word in text


def test_well_formed_endpoints_of_every_kind_are_accepted():
    endpoints = ["tcp/127.0.0.1:7447", "tcp/[::1]:7447", "udp/localhost:7448",
                 "tcp/headd-robot.lab.example:7447", "ws/0.0.0.0:8000",
                 "tcp/192.168.0.10:7447#iface=eth0", "unixsock-stream//run/headd/zenoh.sock",
                 "tls/router.example:7447", "quic/[fe80::1%eth0]:7447"]
    config = parse_config({"zenoh": {"listen": endpoints[:8], "connect": endpoints[8:]}})
    assert config.zenoh.listen == tuple(endpoints[:8])


def test_an_error_about_a_huge_value_stays_one_short_line():
    with pytest.raises(ConfigError) as err:
        parse_config({"zenoh": {"listen": ["tcp/127.0.0.1:1" * 10_000]}})
    text = str(err.value)
    assert "\n" not in text and len(text) < 400


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read config file"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[motion\nbackend = 'trc'\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)


@pytest.mark.parametrize("content,words", [
    (b'[head]\nname = "k\xf6ln"\n', ["not UTF-8 text", "byte 0xf6 on line 2"]),
    (b"a = " + b"{b = " * 5000 + b"1" + b"}" * 5000, ["nested too deeply"]),
    (b"a = " + b"[" * 5000 + b"]" * 5000, ["nested too deeply"]),
    (b"# " + b"x" * (1 << 20) + b"\n", ["larger than 1024 KiB"]),
])
def test_files_that_are_no_config_are_refused_in_one_line(tmp_path, content, words):
    path = tmp_path / "head.toml"
    path.write_bytes(content)
    with pytest.raises(ConfigError) as err:
        load_config(path)
    text = str(err.value)
    assert text.startswith(f"{path}: ") and "\n" not in text
    for word in words:
        assert word in text


def test_only_a_regular_file_is_read(tmp_path):
    with pytest.raises(ConfigError, match="it is a directory, not a regular file"):
        load_config(tmp_path)
    with pytest.raises(ConfigError, match="it is a device, not a regular file"):
        load_config("/dev/null")


def test_a_password_file_that_is_a_fifo_is_refused_not_waited_on(tmp_path):
    import os
    import threading

    fifo = tmp_path / "password"
    os.mkfifo(fifo)
    outcome: list[BaseException | str] = []

    def read() -> None:
        try:
            outcome.append(read_secret(str(fifo), "zenoh.password_file"))
        except BaseException as err:      # noqa: BLE001 - the outcome is the test
            outcome.append(err)
    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    reader.join(timeout=5)
    if reader.is_alive():                 # unblock the reader: open the FIFO's other end
        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        reader.join(timeout=5)
        pytest.fail("read_secret waited on a FIFO")
    assert isinstance(outcome[0], ConfigError)
    assert "zenoh.password_file" in str(outcome[0]) and "a FIFO" in str(outcome[0])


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
