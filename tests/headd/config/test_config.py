"""Config validation: every error names the key, the value and what is allowed."""

from __future__ import annotations

import dataclasses
import pathlib
import re
import tomllib

import pytest

from headd.config import (
    SECTIONS,
    AxisSection,
    ConfigError,
    default_config,
    load_config,
    parse_config,
    read_secret,
    settings_of,
    to_toml,
)
from headd.drivers.model import AXIS_NAMES
from tests.conftest import ROOT as ROOT_DIR

ROOT = pathlib.Path(ROOT_DIR)


def test_built_in_default_is_the_simulated_kiel_head():
    config = default_config()
    assert config.motion.backend == "sim"
    assert config.model.name == "kiel"
    assert config.model.geometry.baseline_mm == 250.0
    assert set(config.model.axes) == {"pan", "tilt", "left_vergence", "right_vergence"}


def test_show_round_trips_through_toml():
    config = parse_config({"head": {"name": "bench", "model": "humanoid"},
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
    ({"motion": {"backend": 5}}, "motion.backend", ["= 5", "a motion backend's name"]),
    ({"motion": {"baudrate": 12345}}, "motion.baudrate", ["12345", "115200"]),
    ({"motion": {"baudrate": "fast"}}, "motion.baudrate", ['"fast"', "one of"]),
    ({"motion": {"timeout_s": 0}}, "motion.timeout_s", ["= 0", "[0.01, 60]"]),
    ({"motion": {"timeout_s": True}}, "motion.timeout_s", ["true", "a number"]),
    ({"motion": {"backend": "trc"}}, "motion.port", ["trc backend needs a serial"]),
    ({"head": {"name": "my head"}}, "head.name", ['"my head"', "matching"]),
    ({"head": {"model": "icub"}}, "head.model", ['"icub"', '"kiel"', '"humanoid"', '"seed001"']),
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
    # The fault socket is the in-process simulator's alone: a real head's config has none.
    ({"sim": {"faults": "/run/headd/faults"}, "motion": {"backend": "trc", "port": "/dev/ttyS0"}},
     "sim.faults", ["in-process simulator's fault socket", 'motion.backend = "trc" has none']),
    ({"sim": {"faults": "/run/headd/faults"},
      "motion": {"backend": "modbus", "port": "/dev/ttyUSB0"}}, "sim.faults",
     ['motion.backend = "modbus" has none']),
    ({"sim": {"faults": "/tmp/" + "x" * 110}}, "sim.faults", ["at most 107"]),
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
    # The camera controls: each in its range, a value with its automatic mode off, an
    # exposure within a frame; the skew limit.
    ({"cameras": {"gain": -1}}, "cameras.gain", ["-1", "[0, 65535]"]),
    ({"cameras": {"gain": 2.5}}, "cameras.gain", ["2.5", "an integer"]),
    ({"cameras": {"exposure": 0, "auto_exposure": False}}, "cameras.exposure",
     ["= 0", "[1, 10000]"]),
    ({"cameras": {"white_balance": 500, "auto_white_balance": False}},
     "cameras.white_balance", ["500", "[1000, 15000]"]),
    ({"cameras": {"auto_exposure": 1}}, "cameras.auto_exposure", ["= 1", "true or false"]),
    ({"cameras": {"exposure": 100}}, "cameras.exposure",
     ["needs cameras.auto_exposure = false (it is left out)", "its own exposure time"]),
    ({"cameras": {"exposure": 100, "auto_exposure": True}}, "cameras.exposure",
     ["(it is true)"]),
    ({"cameras": {"white_balance": 4600, "auto_white_balance": True}},
     "cameras.white_balance", ["needs cameras.auto_white_balance = false"]),
    ({"cameras": {"exposure": 350, "auto_exposure": False, "fps": 30}}, "cameras.exposure",
     ["(35 ms) is longer than a frame at cameras.fps = 30 (33.3333 ms)", "at most 333"]),
    ({"cameras": {"max_skew_s": 0}}, "cameras.max_skew_s", ["= 0", "[0.0001, 1]"]),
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
    # [ros2]: names ROS 2 takes, rates the cameras give.
    ({"ros2": {"namespace": "headd/kiel"}}, "ros2.namespace", ["does not start with /"]),
    ({"ros2": {"namespace": "/headd/"}}, "ros2.namespace", ["an empty part"]),
    ({"ros2": {"namespace": "/headd/2nd"}}, "ros2.namespace", ["'2nd'", "not starting with"]),
    ({"ros2": {"domain_id": 233}}, "ros2.domain_id", ["233", "[0, 232]"]),
    ({"ros2": {"enabled": True}, "head": {"name": "head-1"}}, "ros2.namespace",
     ['head.name = "head-1"', "/headd/head-1", "give ros2.namespace"]),
    ({"ros2": {"enabled": True, "image_rate_hz": 30.0}}, "ros2.image_rate_hz",
     ["30", "cameras.fps = 25"]),
    ({"motion": {"backend": "replay"}}, "replay.bag", ["needs replay.bag", "headd record"]),
    ({"cameras": {"backend": "replay"}}, "cameras.backend",
     ['needs motion.backend = "replay"', "'sim'"]),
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


# A name another table registers: the config holds the string, the assembly checks the
# name against the table (the config imports neither the backends nor the simulator),
# before anything is built, in the words of every other key's error.
@pytest.mark.parametrize("data,key,words", [
    ({"motion": {"backend": "canbus"}}, "motion.backend",
     ['motion.backend = "canbus": allowed is one of "trc", "modbus", "sim", "replay"']),
    ({"cameras": {"backend": "usb"}}, "cameras.backend",
     ['cameras.backend = "usb": allowed is one of "v4l2", "sim", "replay", "none"']),
    ({"cameras": {"scene": "beach"}}, "cameras.scene",
     ['cameras.scene = "beach": allowed is one of "lab", "plane", "blank", "board"']),
    ({"sim": {"textures": "paintings"}}, "sim.textures",
     ['sim.textures = "paintings": allowed is one of "procedural", "photos"']),
])
def test_a_name_no_table_registers_is_refused_before_anything_is_built(data, key, words):
    from headd.backends import check_assembly, make_motion

    config = parse_config(data, source="head.toml")   # the config holds the string
    for check in (check_assembly, make_motion):
        with pytest.raises(ConfigError) as err:
            check(config)
        assert err.value.key == key
        assert str(err.value).startswith("head.toml: ")
        for word in words:
            assert word in str(err.value)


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
    configs = sorted((ROOT / "configs").glob("*.toml"))
    assert configs
    shapes = {}
    for path in configs:
        config = load_config(path)
        shapes[path.name] = config.model.shape
        if config.model.shape == "bisight-on-unisight":    # the whole head's: real heads
            assert config.motion.backend != "sim"
            assert config.cameras.backend in ("v4l2", "none")
        else:                        # the smaller heads run on the simulator as given
            assert config.motion.backend == "sim"
    assert {load_config(p).motion.backend for p in configs} == {"trc", "modbus", "sim"}
    assert shapes["unisight.toml"] == "unisight" and shapes["bisight.toml"] == "bisight"


def test_hardware_builds_the_configured_backends_unopened():
    from headd.backends import make_cameras, make_motion
    from headd.drivers.modbus import ModbusController
    from headd.drivers.v4l2 import V4l2StereoCamera

    config = parse_config({"head": {"model": "seed001"},
                           "motion": {"backend": "modbus", "transport": "tcp",
                                      "port": "127.0.0.1:1502", "timeout_s": 0.2},
                           "cameras": {"backend": "v4l2", "left": "/dev/video0",
                                       "right": "/dev/video2", "fourcc": "YUYV"}})
    motion = make_motion(config)
    assert isinstance(motion, ModbusController) and not motion.is_open
    assert (motion.transport, motion.port, motion.timeout_s) == ("tcp", "127.0.0.1:1502", 0.2)
    cameras = make_cameras(config, motion).raw        # inside the skew check
    assert isinstance(cameras, V4l2StereoCamera)
    assert (cameras.width, cameras.height, cameras.fourcc) == (400, 300, "YUYV")
    assert cameras.paths == {"left": "/dev/video0", "right": "/dev/video2"}
    # "seed001", the humanoid head's older name, is still taken, and shown by its name.
    assert config.model.name == config.head.model == "humanoid"


@pytest.mark.parametrize("backend,extra", [("sim", {}), ("trc", {"port": "/dev/ttyS0"}),
                                           ("modbus", {"port": "/dev/ttyUSB0"})])
def test_the_position_margin_reaches_every_backend(backend, extra):
    from headd.backends import make_motion

    assert default_config().motion.position_margin_deg == 5.0
    config = parse_config({"motion": {"backend": backend, "position_margin_deg": 2.5, **extra},
                           "cameras": {"backend": "none"}})
    assert config.to_dict()["motion"]["position_margin_deg"] == 2.5
    assert make_motion(config).position_margin_deg == 2.5
    for bad in (-1.0, 91.0, "3"):
        with pytest.raises(ConfigError, match=r"motion\.position_margin_deg = .*\[0, 90\]"):
            parse_config({"motion": {"position_margin_deg": bad}})


# ---- one definition of each key: the section dataclasses ----------------------------------
CONTROL_KEYS = ("auto_exposure", "exposure", "gain", "auto_white_balance", "white_balance")


def _defined_keys() -> set[str]:
    """Every dotted key, read from the dataclasses' own fields."""
    keys = {f"{table}.{f.name}" for table, cls in SECTIONS.items()
            for f in dataclasses.fields(cls)}
    return keys | {f"axes.{axis}.{f.name}" for axis in AXIS_NAMES
                   for f in dataclasses.fields(AxisSection)}


def _dotted(tables: dict, prefix: str = "") -> set[str]:
    out: set[str] = set()
    for key, value in tables.items():
        out |= _dotted(value, f"{prefix}{key}.") if isinstance(value, dict) else {prefix + key}
    return out


@pytest.mark.parametrize("path", [None, "configs/kiel-trc.toml", "configs/modbus-az.toml"])
def test_show_writes_every_key_of_the_dataclasses_and_no_other(path):
    config = load_config(None if path is None else ROOT / path)
    shown = tomllib.loads(to_toml(config.to_dict()))
    # A camera control left out stays the camera's own (None), which TOML cannot write.
    own = {f"cameras.{key}" for key in CONTROL_KEYS}
    assert all(getattr(config.cameras, key) is None for key in CONTROL_KEYS)
    assert _dotted(shown) == _defined_keys() - own
    for table, cls in SECTIONS.items():       # in the dataclass's order, with its values
        assert list(shown[table]) == [f.name for f in dataclasses.fields(cls)
                                      if f"{table}.{f.name}" not in own]
        for key, value in shown[table].items():
            expected = getattr(config.section(table), key)
            assert value == (list(expected) if isinstance(expected, tuple) else expected)
    for axis in AXIS_NAMES:
        assert shown["axes"][axis] == {f.name: getattr(config.model.axes[axis], f.name)
                                       for f in dataclasses.fields(AxisSection)}


def test_show_writes_the_camera_controls_given_and_reads_back_the_same():
    given = {"auto_exposure": False, "exposure": 120, "gain": 3, "auto_white_balance": True}
    config = parse_config({"cameras": given})
    shown = tomllib.loads(to_toml(config.to_dict()))["cameras"]
    assert {k: shown[k] for k in given} == given and "white_balance" not in shown
    assert parse_config({"cameras": shown}).cameras == config.cameras


def test_the_preset_sections_are_the_fields_of_the_head_model():
    from headd.drivers.model import HEAD_MODELS, AxisSpec, CameraSpec, HeadGeometry

    def names(cls: type) -> list[str]:
        return [f.name for f in dataclasses.fields(cls)]

    assert names(SECTIONS["geometry"]) == names(HeadGeometry)
    assert names(SECTIONS["camera"]) == names(CameraSpec)
    assert names(AxisSection) == [n for n in names(AxisSpec) if n != "name"]
    # None is "the preset's": a file that names no key gets the preset whole.
    for cls in (SECTIONS["geometry"], SECTIONS["camera"], AxisSection):
        assert all(s.default is None and s.derived for s in settings_of(cls).values())
    for name, preset in HEAD_MODELS.items():
        assert parse_config({"head": {"model": name}}).model == preset


def test_every_key_has_help_and_a_rule_of_what_is_allowed():
    for table, cls in [*SECTIONS.items(), ("axes.pan", AxisSection)]:
        for key, s in settings_of(cls).items():
            assert s.doc and s.allowed(), f"{table}.{key}"
            assert s.kind in (int, float, str, bool, list), f"{table}.{key}"


def test_docs_config_md_is_what_the_dataclasses_generate():
    from headd.backends import assembly_names
    from headd.config.doc import config_markdown

    committed = (ROOT / "docs" / "config.md").read_text()
    assert committed == config_markdown(assembly_names()), (
        "docs/config.md is out of date: headd config doc > docs/config.md")
    assert '| one of "trc", "modbus", "sim", "replay" |' in committed   # the table's names


def _documented_keys(text: str) -> set[str]:
    """The keys docs/config.md has a row for (each key of [axes.<name>] for every axis)."""
    keys: set[str] = set()
    table = None
    for line in text.splitlines():
        if m := re.fullmatch(r"## \[(.+)\]", line.replace("\\", "")):
            table = m.group(1)
        elif line.startswith("## "):
            table = None
        elif table and (m := re.match(r"\| `(\w+)` \|", line)):
            axes = AXIS_NAMES if table == "axes.<name>" else [None]
            keys |= {f"axes.{a}.{m.group(1)}" if a else f"{table}.{m.group(1)}" for a in axes}
        elif m := re.match(r"\| `([\w.]+)` \| `", line):          # the presets' table
            keys.add(m.group(1))
    return keys


_TABLES = "head|motion|zenoh|daemon|cameras|camera|geometry|axes"
_FILE_SUFFIXES = {"py", "toml", "md", "txt", "service"}
_JOINING_WORDS = {"and", "or", "with", "is", "x"}       # "[geometry] and [camera]"


def _named_keys(text: str, toml: bool) -> set[str]:
    """The keys a text names: `table.key`, "[table] key", and the `key = VALUE` lines (also
    commented out ones; VALUE a TOML value, not prose) under a [table] line — in a TOML
    file, or in the README's indented examples."""
    keys = set()
    for m in re.finditer(rf"(?<![\w/.-])((?:{_TABLES})\.[a-z_]+(?:\.[a-z_]+)?)\b(?![\w/-])",
                         text):
        if m.group(1).rsplit(".", 1)[1] not in _FILE_SUFFIXES:
            keys.add(m.group(1))
    keys |= {f"{t}.{k}" for t, k in re.findall(rf"\[({_TABLES})\] ([a-z_]+)\b", text)
             if k not in _JOINING_WORDS}
    table = None
    for line in text.splitlines():
        if not toml and line and not line.startswith("    "):
            table = None                      # out of an indented example
        if m := re.fullmatch(r"\s*\[([\w.]+)\]\s*(#.*)?", line):
            table = m.group(1)
        elif table and (m := re.match(r'\s*#?\s*([a-z_]+) = (["\[\d+-]|true|false)', line)):
            keys.add(f"{table}.{m.group(1)}")
    return keys


def _unknown_keys(text: str, toml: bool) -> set[str]:
    """What a text names that is neither a key nor a table."""
    tables = set(SECTIONS) | {f"axes.{axis}" for axis in AXIS_NAMES}
    return _named_keys(text, toml) - _defined_keys() - tables


def test_every_key_the_docs_name_exists():
    defined = _defined_keys()
    documented = _documented_keys((ROOT / "docs" / "config.md").read_text())
    assert documented == defined                    # every key, and only those
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")),
                 *sorted((ROOT / "configs").glob("*.toml"))]:
        assert _unknown_keys(path.read_text(), toml=path.suffix == ".toml") == set(), path.name
    guides = set().union(*(_named_keys((ROOT / "docs" / name).read_text(), toml=False)
                           for name in ("hardware.md", "deployment.md")))
    assert {"motion.baudrate", "zenoh.listen", "zenoh.operators", "daemon.stall_limit_s",
            "cameras.fourcc"} <= guides             # the parser finds what is there


def test_the_checks_of_the_docs_catch_a_key_that_does_not_exist():
    text = ("set `motion.baud_rate`, or [zenoh] listn (not [zenoh] listen):\n\n"
            "    [daemon]\n    stall_limit = 3\n    state_rate_hz = 5\n")
    assert _unknown_keys(text, toml=False) == {"motion.baud_rate", "zenoh.listn",
                                               "daemon.stall_limit"}
    assert _unknown_keys("[axes.pan]\n# motr = 1\n# speed = what it says\n[axes.roll]\n",
                         toml=True) == {
        "axes.pan.motr", "axes.roll"}
    assert _unknown_keys("see head.toml, headd/daemon.py; [camera] and [geometry]",
                         toml=False) == set()


def test_a_default_the_prose_gives_is_the_dataclasses_default():
    """`table.key` (VALUE unit) in the README and docs/*.md: VALUE is the key's default."""
    given = []
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        given += re.findall(r"`(\w+)\.(\w+)` \((?:`(\w+)` by default|(-?[\d.]+) ?(?:s|Hz|°))\)",
                            path.read_text())
    assert len(given) >= 4
    for table, key, word, number in given:
        default = settings_of(SECTIONS[table])[key].default
        assert (word or float(number)) == default, f"{table}.{key}"


def test_defaults_repeated_elsewhere_are_read_from_the_sections():
    from headd.backends import assembly_names
    from headd.bus.session import BusSettings
    from headd.cli import build_parser
    from headd.explorer import ExploreSettings

    config = default_config()
    region = (config.daemon.azimuth, config.daemon.elevation)
    assert (ExploreSettings().azimuth, ExploreSettings().elevation) == region
    bus = BusSettings()
    assert (bus.mode, bus.listen, bus.connect) == (config.zenoh.mode, config.zenoh.listen,
                                                  config.zenoh.connect)
    parser = build_parser()
    args = parser.parse_args(["explore"])
    # Not given: the region of the config in use (the built-in's, or a replay's --config).
    assert (args.azimuth, args.elevation) == (None, None)
    assert args.connect == config.zenoh.listen[0] and args.head == config.head.name
    choices = {a.dest: a.choices for sub in _subparsers(parser) for a in sub._actions}
    assert choices["scene"] == assembly_names()["cameras.scene"]
    assert choices["textures"] == assembly_names()["sim.textures"]
    assert choices["model"] == settings_of(SECTIONS["head"])["model"].choices


def _subparsers(parser):
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                yield sub
                yield from _subparsers(sub)
