"""Bags whose files are not what a bag's are, through the commands that read them (real
processes): a FIFO for the .mcap, a metadata.yaml of 200 MB, a killed bag with bytes
flipped: each refused in one line that says what is wrong, at once, nothing left
behind; and a replay of a bag without a topic asked for reads none of it."""

from __future__ import annotations

import os
import random

import pytest

from headd.ros2.bag import read_messages
from tests.conftest import headd
from tests.headd.ros2.test_replay import write_bag

COMMANDS = {"explore": ("explore", "--replay"), "bench-vision": ("bench", "vision", "--replay")}


def one_line(result) -> str:
    """The one line of a refusal (exit code 1 or 2, no traceback)."""
    assert result.returncode in (1, 2), result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    return lines[0]


@pytest.fixture
def fifo_bag(tmp_path):
    """A closed bag whose .mcap was replaced by a FIFO nobody writes to."""
    bag = tmp_path / "b"
    write_bag(bag, 3, skew_s=0.0)
    (mcap,) = bag.glob("*.mcap")
    mcap.unlink()
    os.mkfifo(mcap)
    return bag


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_a_replay_of_a_bag_whose_mcap_is_a_fifo_is_refused_at_once(command, fifo_bag):
    line = one_line(headd(*COMMANDS[command], str(fifo_bag), timeout=30))
    assert "b.mcap: it is a FIFO, not a regular file" in line, line


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_a_replay_of_a_bag_with_a_huge_metadata_yaml_is_refused_at_once(command, tmp_path):
    bag = tmp_path / "b"
    write_bag(bag, 3, skew_s=0.0)
    with open(bag / "metadata.yaml", "r+b") as f:        # sparse: 200 MB on no disk
        f.truncate(200_000_000)
    line = one_line(headd(*COMMANDS[command], str(bag), timeout=30))
    assert "metadata.yaml: it is larger than 1024 KiB" in line, line


def test_repair_of_a_fifo_is_refused_and_leaves_nothing_behind(fifo_bag, tmp_path):
    (fifo_bag / "metadata.yaml").unlink()               # a killed recorder's bag
    line = one_line(headd("record", str(fifo_bag), "--repair", timeout=30))
    assert "b.mcap: it is a FIFO, not a regular file" in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b"]     # no b.repairing


def test_repair_of_flipped_bytes_says_what_is_wrong(tmp_path):
    """200 bytes flipped in the records of channels and messages: the record at fault
    named (the channel a message names, which nothing declared), not a bare number."""
    bag = tmp_path / "b"
    write_bag(bag, 20, skew_s=0.0)
    (bag / "metadata.yaml").unlink()
    (mcap,) = bag.glob("*.mcap")
    data = bytearray(mcap.read_bytes())
    for i in random.Random(3).sample(range(8, len(data)), 200):   # seed 3: a channel id
        data[i] ^= 0xFF
    mcap.write_bytes(bytes(data))
    line = one_line(headd("record", str(bag), "--repair", timeout=30))
    assert "not a bag headd can repair: a message on channel" in line, line
    assert "which no channel record before it declares" in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b"]


def test_a_bag_without_a_topic_asked_for_reads_nothing_of_it(tmp_path):
    """explore --replay reads the daemon's /depth/point after the replay: a bag without
    it gave every message of every topic instead (rosbags reads no connection as all)."""
    write_bag(tmp_path / "b", 3, skew_s=0.0)
    assert list(read_messages(tmp_path / "b", [])) == []
    assert list(read_messages(tmp_path / "b", ["/headd/sim/depth/point"])) == []
    assert len(list(read_messages(tmp_path / "b", ["/headd/sim/state"]))) == 1
