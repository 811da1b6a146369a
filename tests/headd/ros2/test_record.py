"""Issue 18, Done-when 3 and 4: ``headd record`` during ``headd run --once`` (real
processes on a loopback Zenoh endpoint) writes a bag that rosbags reads with every topic
and the state rate's count; a SIGTERM leaves a complete bag; no daemon is one line; and
``headd explore --replay`` of that bag measures the recorded depth points again."""

from __future__ import annotations

import bisect
import json
import selectors
import signal
import subprocess
import sys
import time

import pytest
from rosbags.rosbag2 import Reader, ReaderError
from rosbags.typesys import Stores, get_typestore

from tests.conftest import ROOT, free_port, headd

STATE_RATE_HZ = 10.0
ROS_TOPICS = ["joint_states", "depth_point", "depth_map", "left/image_raw/compressed",
              "right/image_raw/compressed", "left/camera_info", "right/camera_info",
              "left/image_raw", "right/image_raw"]
JSON_TOPICS = ["state", "vergence", "depth/point", "depth/map"]


def config_file(tmp_path, endpoint: str) -> str:
    path = tmp_path / "ros.toml"
    path.write_text(f'[zenoh]\nlisten = ["{endpoint}"]\n[daemon]\nazimuth = [-20.0, 10.0]\n'
                    f"state_rate_hz = {STATE_RATE_HZ}\n[ros2]\nenabled = true\n")
    return str(path)


def start(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "headd", *args], cwd=ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def bag_messages(path) -> dict[str, list]:
    """Every message of the bag, decoded, by topic (rosbags' reader, its own type store)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    out: dict[str, list] = {}
    with Reader(path) as reader:
        for connection, _, data in reader.messages():
            out.setdefault(connection.topic, []).append(
                store.deserialize_cdr(data, connection.msgtype))
    return out


def read_progress(recorder: subprocess.Popen[str], enough, timeout_s: float = 90.0) -> list[str]:
    """The recorder's progress lines (a line a second on stderr: "recording PATH: N
    messages, M MB, S s") until ``enough(lines)``."""
    assert recorder.stderr is not None
    lines: list[str] = []
    ready = selectors.DefaultSelector()
    ready.register(recorder.stderr, selectors.EVENT_READ)
    deadline = time.monotonic() + timeout_s
    while not enough(lines):
        assert ready.select(timeout=max(0.0, deadline - time.monotonic())), (
            "no progress from the recorder", lines)
        line = recorder.stderr.readline()
        assert line, ("the recorder ended early", lines)
        lines.append(line)
    return lines


def mb_in(line: str) -> float:
    """The megabytes of a progress line (0 for another line)."""
    if not line.startswith("recording ") or " messages, " not in line:
        return 0.0
    return float(line.split(" messages, ")[1].split(" MB")[0])


def messages_in(line: str) -> int:
    """The message count of a progress line (0 for another line, a log's)."""
    if not line.startswith("recording ") or " messages, " not in line:
        return 0
    return int(line.split(": ", 1)[1].split(" messages")[0])


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory):
    """A bag recorded (with the whole frames) over one ``headd run --once``."""
    tmp_path = tmp_path_factory.mktemp("record")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    config = config_file(tmp_path, endpoint)
    bag = tmp_path / "run"
    recorder = start("record", str(bag), "--images", "--wait", "60", "--connect", endpoint)
    # Up and waiting, however long it took to start (a second's head start was a guess
    # at that): it connects as soon as the daemon listens, before the daemon has homed.
    assert "waiting up to 60 s for the daemon 'sim'" in read_progress(recorder, bool)[0]
    run = headd("run", "--once", "--config", config, timeout=180)
    try:
        out, err = recorder.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        recorder.kill()
        _, err = recorder.communicate()
        pytest.fail(f"the recorder did not end with the run: {err[-2000:]}\n"
                    f"the run: {run.stderr[-2000:]}")
    assert run.returncode == 0, run.stderr
    assert recorder.returncode == 0, err
    return bag, config, run, out


def test_the_bag_of_a_run_has_every_topic_at_its_rate(recorded_run):
    bag, _, run, out = recorded_run
    assert "the daemon went away" in out
    messages = bag_messages(bag)
    expected = ({f"/headd/sim/{t}" for t in ROS_TOPICS + JSON_TOPICS} | {"/tf", "/tf_static"})
    assert expected <= set(messages), expected - set(messages)
    states = [json.loads(m.data) for m in messages["/headd/sim/state"]]
    span_s = states[-1]["t"] - states[0]["t"]
    assert span_s > 3.0
    for topic in ("/headd/sim/joint_states", "/tf", "/headd/sim/state"):
        count = len(messages[topic])
        assert abs(count - (STATE_RATE_HZ * span_s + 1)) <= 0.05 * STATE_RATE_HZ * span_s, (
            topic, count, span_s)
    # The points the run printed, in the bag's JSON and its PointStamped.
    points = [json.loads(m.data) for m in messages["/headd/sim/depth/point"]]
    assert len(points) == len(messages["/headd/sim/depth_point"]) >= 3
    assert f"explored: {len(points)} points" in run.stdout
    # Every frame the loop grabbed, both images: each vergence cycle has its frame.
    lefts, rights = messages["/headd/sim/left/image_raw"], messages["/headd/sim/right/image_raw"]
    assert len(lefts) == len(rights)
    stamps = sorted(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in lefts)
    cycles = [json.loads(m.data)["exposure_t"] for m in messages["/headd/sim/vergence"]]
    # (Each side converted from the monotonic clock at its own moment: microseconds apart.)
    unmatched = [t for t in cycles
                 if abs(stamps[min(bisect.bisect(stamps, t), len(stamps) - 1)] - t) > 1e-3
                 and abs(stamps[max(bisect.bisect(stamps, t) - 1, 0)] - t) > 1e-3]
    assert not unmatched, (len(unmatched), len(cycles))


def test_a_replay_measures_the_recorded_points_again(recorded_run):
    bag, config, run, out = recorded_run
    replay = headd("explore", "--replay", str(bag), "--config", config, "--json", timeout=120)
    assert replay.returncode == 0, replay.stderr
    result = json.loads(replay.stdout)
    recorded = result["recorded"]
    why = (result["summary"], result["failures"], out, run.stderr)
    assert len(result["points"]) == len(recorded) >= 3, why
    for again, then in zip(result["points"], recorded, strict=True):
        assert abs(again["z_mm"] - then["z_mm"]) <= 0.001 * then["z_mm"], (again, then)
        assert abs(again["azimuth_deg"] - then["azimuth_deg"]) < 0.01
        assert again["cycles"] == then["cycles"]


def test_the_replay_backends_in_a_config_play_the_bag_and_the_daemon_refuses_them(
        recorded_run, tmp_path):
    bag, _, _, _ = recorded_run
    config = tmp_path / "replay.toml"
    config.write_text(f'[motion]\nbackend = "replay"\n[replay]\nbag = "{bag}"\n'
                      "[daemon]\nazimuth = [-20.0, 10.0]\n")
    replay = headd("explore", "--config", str(config), "--json", timeout=120)
    assert replay.returncode == 0, replay.stderr
    result = json.loads(replay.stdout)
    assert len(result["points"]) == len(result["recorded"]) >= 3
    for again, then in zip(result["points"], result["recorded"], strict=True):
        assert abs(again["z_mm"] - then["z_mm"]) <= 0.001 * then["z_mm"]
    refused = headd("run", "--config", str(config))
    assert refused.returncode == 2 and refused.stderr.count("\n") == 1
    assert "headd explore" in refused.stderr


def test_bench_vision_on_the_recorded_pairs(recorded_run):
    bag, _, _, _ = recorded_run
    result = headd("bench", "vision", "--replay", str(bag), "--repeats", "2", "--rounds", "1",
                   timeout=120)
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert out["pairs"] >= 3 and out["shape"] == [480, 512]
    # Converged pairs: what the loop left at the centre is a fraction of a pixel.
    assert out["centre_residual_px"]["median_abs"] < 0.25
    assert len(out["disparity_map_against_stereo_bm"]["rounds"]) == 1


def test_a_sigterm_leaves_a_complete_bag(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    config = config_file(tmp_path, endpoint)
    daemon = start("run", "--config", config)
    try:
        bag = tmp_path / "cut"
        recorder = start("record", str(bag), "--wait", "60", "--connect", endpoint)
        # Some seconds of samples, however slowly the daemon came up: at 10 Hz each of
        # state, joint_states and /tf, and the loop's vergence samples, 200 messages hold
        # several states (a bag that merely existed for 2 s once held none).
        read_progress(recorder, lambda lines: bool(lines) and messages_in(lines[-1]) >= 200)
        recorder.send_signal(signal.SIGTERM)
        out, err = recorder.communicate(timeout=30)
    finally:
        daemon.send_signal(signal.SIGINT)
        daemon.communicate(timeout=30)
    assert recorder.returncode == 0, err
    messages = bag_messages(bag)
    assert len(messages["/headd/sim/state"]) >= 5 and len(messages["/headd/sim/joint_states"]) >= 5
    assert f"wrote {bag}" in out


def test_record_refuses_a_bad_namespace_or_domain_in_one_line(tmp_path):
    for option, value, words in (("--namespace", "/", "no ROS namespace"),
                                 ("--namespace", "headd/x", "does not start with /"),
                                 ("--domain-id", "300", "0-232")):
        result = headd("record", str(tmp_path / "x"), option, value)
        assert result.returncode == 2 and words in result.stderr
        assert not (tmp_path / "x").exists()


def test_record_with_no_daemon_fails_in_one_line(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    result = headd("record", str(tmp_path / "none"), "--connect", endpoint)
    assert result.returncode == 1
    assert result.stderr.count("\n") == 1 and "headd record:" in result.stderr
    assert endpoint in result.stderr
    assert not (tmp_path / "none").exists()


def test_a_killed_recording_is_repaired_to_all_but_its_last_chunk(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    daemon = start("run", "--config", config_file(tmp_path, endpoint))
    bag = tmp_path / "killed"
    try:
        recorder = start("record", str(bag), "--images", "--wait", "60", "--connect", endpoint)
        # Some chunks (about 1 MiB each) written, however slowly they came.
        progress = read_progress(recorder, lambda lines: bool(lines) and mb_in(lines[-1]) >= 3)
        recorder.kill()
        recorder.wait(timeout=10)
    finally:
        daemon.send_signal(signal.SIGINT)
        daemon.communicate(timeout=30)
    assert not (bag / "metadata.yaml").exists()
    with pytest.raises((ReaderError, FileNotFoundError)):    # rosbags cannot read it
        bag_messages(bag)
    repaired = headd("record", str(bag), "--repair")
    assert repaired.returncode == 0, repaired.stderr
    assert (tmp_path / "killed.killed").is_dir()
    reported_mb = mb_in(progress[-1])
    store = get_typestore(Stores.ROS2_JAZZY)
    got_bytes, topics = 0, set()
    with Reader(bag) as reader:
        for connection, _, data in reader.messages():
            store.deserialize_cdr(data, connection.msgtype)     # each whole and readable
            got_bytes += len(data)
            topics.add(connection.topic)
    # All but the last chunk (about 1 MiB, a message more at most) of what it had when
    # it last said so.
    assert got_bytes / 1e6 >= reported_mb - 1.4, (got_bytes, progress[-1])
    assert {"/headd/sim/state", "/headd/sim/left/image_raw", "/tf"} <= topics
