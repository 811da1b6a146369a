"""The replay's reading of a bag, on bags written here: left and right images paired in
their order even a frame period apart, a lost partner dropped, each frame's joints the
vergence cycle's of its exposure or a state at rest near it, or a clear error; and a
killed bag's whole chunks read from its start."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from headd.ros2 import messages as msg
from headd.ros2.bag import BagError, BagWriter
from headd.ros2.mcap_scan import messages as scan
from headd.ros2.replay import ReplayTimeline

JOINTS = {"pan": 1.0, "tilt": 2.0, "left_vergence": 3.0, "right_vergence": 4.0}
T0 = 1_800_000_000.0
PERIOD = 0.04


def image(value: int) -> np.ndarray:
    return np.full((6, 8), value, np.uint8)


def write_bag(path, frames: int, skew_s: float, lose_right: set[int] = frozenset(),
              cycles: bool = True, rest_at: float | None = T0) -> None:
    bag = BagWriter(path)
    ns = 0
    if rest_at is not None:
        axes = {n: {"position_deg": v, "in_position": True} for n, v in JOINTS.items()}
        bag.write_text("/headd/sim/state", ns, json.dumps({"t": rest_at, "axes": axes}))
    for k in range(frames):
        t = T0 + k * PERIOD
        ns += 1
        if cycles:
            bag.write_text("/headd/sim/vergence", ns, json.dumps(
                {"exposure_t": t, "converged": False,
                 "joints_deg": {**JOINTS, "left_vergence": 3.0 + k}}))
        bag.write("/headd/sim/left/image_raw", msg.IMAGE, ns, msg.image(image(k), t, "l"))
        if k not in lose_right:
            bag.write("/headd/sim/right/image_raw", msg.IMAGE, ns,
                      msg.image(image(100 + k), t + skew_s, "r"))
    bag.close()


def test_pairs_are_taken_in_order_even_a_frame_period_apart(tmp_path):
    write_bag(tmp_path / "b", 6, skew_s=0.035)            # the right 35 ms after the left
    frames = list(ReplayTimeline(tmp_path / "b").frames())
    assert [(int(f.frame.left[0, 0]), int(f.frame.right[0, 0])) for f in frames] == [
        (k, 100 + k) for k in range(6)]
    assert [f.joints["left_vergence"] for f in frames] == [3.0 + k for k in range(6)]


def test_a_frame_whose_partner_was_lost_is_dropped_and_the_rest_stay_paired(tmp_path):
    write_bag(tmp_path / "b", 6, skew_s=0.0, lose_right={2})
    frames = list(ReplayTimeline(tmp_path / "b").frames())
    assert [(int(f.frame.left[0, 0]), int(f.frame.right[0, 0])) for f in frames] == [
        (0, 100), (1, 101), (3, 103), (4, 104), (5, 105)]


def test_a_frame_outside_a_loop_takes_the_state_at_rest_near_it_or_is_refused(tmp_path):
    write_bag(tmp_path / "near", 2, skew_s=0.0, cycles=False, rest_at=T0 + 0.1)
    assert [f.joints for f in ReplayTimeline(tmp_path / "near").frames()] == [JOINTS] * 2
    write_bag(tmp_path / "far", 2, skew_s=0.0, cycles=False, rest_at=T0 - 30.0)
    with pytest.raises(BagError, match="no joint angles for the frame"):
        list(ReplayTimeline(tmp_path / "far").frames())


def test_a_bag_without_whole_frames_says_how_to_record_one(tmp_path):
    bag = BagWriter(tmp_path / "b")
    bag.write_text("/headd/sim/state", 1, "{}")
    bag.close()
    with pytest.raises(BagError, match="headd record --images"):
        ReplayTimeline(tmp_path / "b")


def test_a_killed_bag_gives_its_whole_chunks_and_garbage_is_refused(tmp_path):
    write_bag(tmp_path / "b", 3, skew_s=0.0)
    (mcap,) = (tmp_path / "b").glob("*.mcap")
    whole = list(scan(mcap))
    assert len(whole) == 1 + 3 * 3 and whole[0][:2] == ("/headd/sim/state", msg.STRING)
    # Cut inside the (one) chunk, which follows the magic and the header record: nothing
    # whole is left, and nothing is made up.
    data = mcap.read_bytes()
    header_end = 8 + 9 + struct.unpack_from("<Q", data, 9)[0]
    assert data[header_end] == 0x06                       # the chunk
    chunk_length = struct.unpack_from("<Q", data, header_end + 1)[0]
    with open(mcap, "r+b") as f:
        f.truncate(header_end + 9 + chunk_length // 2)
    assert list(scan(mcap)) == []
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"not an mcap at all")
    with pytest.raises(ValueError, match="not an MCAP file"):
        list(scan(garbage))
