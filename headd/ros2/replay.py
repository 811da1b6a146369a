"""A recording played back as a head: ``headd explore --replay BAG`` runs the explorer on
the frames a daemon's control loop grabbed (``headd record --images``), with the joint
angles it had at each, on the bag's own time.

Motion is read-only: a move is not made, it only means that the head is next where the
next recorded frame shows it. The joints of a frame are those the vergence loop
interpolated for its exposure (each ``vergence`` sample carries them); of a frame
grabbed outside a loop (a view's gaze candidates, taken with the head at rest), the
nearest ``state`` whose axes were in position. With the same vision, the explorer makes
the same decisions on the same frames, so it grabs them in the recorded order and
measures the same points again; a vision that decides otherwise gets the frames that
come next, and runs out of them at the recording's end (:class:`ReplayEnded`).
"""

from __future__ import annotations

import bisect
import json
import math
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from headd.drivers.errors import HeadError
from headd.drivers.interface import (
    AxisState,
    ControllerInfo,
    MotionController,
    StereoCamera,
    StereoFrame,
)
from headd.drivers.model import AxisSpec, HeadModel
from headd.ros2.bag import BagError, bag_topics, read_messages
from headd.ros2.messages import IMAGE, STRING, image_pixels

MATCH_S = 0.005           # a vergence cycle's exposure and its frame's stamp, at most apart
REST_S = 0.5              # a frame outside a loop and the state at rest, at most apart
BEFORE_S = 1e-4           # the head is at the next frame's pose just before its exposure


class ReplayEnded(HeadError):
    """The recording has no more frames."""


@dataclass
class RecordedFrame:
    frame: StereoFrame
    joints: dict[str, float]


def _stamp(message: Any) -> float:
    return message.header.stamp.sec + message.header.stamp.nanosec * 1e-9


def _topic(topics: dict[str, tuple[str, int]], suffix: str, ros_type: str, path: Path, *,
           required: bool = True) -> str | None:
    """The one topic ``*<suffix>`` of ``ros_type`` (not ``required``: None if none)."""
    found = [t for t, (kind, _) in topics.items() if t.endswith(suffix) and kind == ros_type]
    if not found and not required:
        return None
    if len(found) != 1:
        what = "none" if not found else ", ".join(found)
        raise BagError(f"{path}: expected one topic */{suffix.lstrip('/')} of {ros_type}, "
                       f"found {what} (recorded with headd record --images?)")
    return found[0]


class ReplayTimeline:
    """The bag's frames in order, each with its joints; where the replayed head is."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        topics = bag_topics(self.path)
        self._left = str(_topic(topics, "/left/image_raw", IMAGE, self.path))
        self._right = str(_topic(topics, "/right/image_raw", IMAGE, self.path))
        self.converged: list[float] = []    # exposures of the cycles that converged
        self._cycles, self._rests = self._joints(
            _topic(topics, "/vergence", STRING, self.path, required=False),  # none: no loop
            str(_topic(topics, "/state", STRING, self.path)))
        self._frames = self._stream()
        self._ahead: deque[RecordedFrame] = deque()
        self.grabbed = 0                 # frames handed out
        self.current: RecordedFrame | None = None
        self.moved = True                # before the first frame: the head is at its pose

    def _joints(self, vergence: str | None, state: str
                ) -> tuple[list[tuple[float, dict]], list[tuple[float, dict]]]:
        """(exposure, joints) of every vergence cycle; (time, joints) of every state with
        each axis in position."""
        cycles, rests = [], []
        for topic, _, message in read_messages(self.path, [t for t in (vergence, state) if t]):
            try:
                body = json.loads(message.data)
                if topic == vergence and body.get("joints_deg") and body.get("exposure_t"):
                    cycles.append((float(body["exposure_t"]), dict(body["joints_deg"])))
                    if body.get("converged"):
                        self.converged.append(float(body["exposure_t"]))
                elif topic == state and all(a["in_position"] for a in body["axes"].values()):
                    rests.append((float(body["t"]), {n: float(a["position_deg"])
                                                     for n, a in body["axes"].items()}))
            except (ValueError, TypeError, KeyError, AttributeError) as err:
                raise BagError(f"{self.path}: a {topic} message is not headd's JSON "
                               f"({type(err).__name__}: {err})") from None
        cycles.sort(key=lambda c: c[0])
        return cycles, rests

    def joints_at(self, t: float) -> dict[str, float]:
        """The joints of a frame exposed at ``t``."""
        i = bisect.bisect_left(self._cycles, t, key=lambda c: c[0])
        near = min(self._cycles[max(0, i - 1):i + 1], key=lambda c: abs(c[0] - t), default=None)
        if near is not None and abs(near[0] - t) <= MATCH_S:
            return dict(near[1])
        rest = min(self._rests, key=lambda r: abs(r[0] - t), default=None)
        if rest is None or abs(rest[0] - t) > REST_S:
            raise BagError(f"{self.path}: no joint angles for the frame at {t:.3f} (no vergence "
                           f"cycle of its exposure, no state at rest within {REST_S:g} s)")
        return dict(rest[1])

    def _stream(self) -> Iterator[RecordedFrame]:
        """The pairs: the left and right images of the bag, each camera's in the order
        they were grabbed. A pair's two exposures may lie up to a frame period apart,
        but by about the same each time (the cameras' skew, learnt from the pairs
        before); an image whose partner was lost sits off that skew by half a frame
        period or more, and is dropped."""
        lefts: deque[tuple[float, np.ndarray]] = deque()
        rights: deque[tuple[float, np.ndarray]] = deque()
        skews: deque[float] = deque(maxlen=16)
        sequence, period, last_left = 0, math.inf, math.nan
        for topic, _, message in read_messages(self.path, [self._left, self._right]):
            try:
                image = (_stamp(message), image_pixels(message))
            except ValueError as err:
                raise BagError(f"{self.path}: {topic}: {err}") from None
            (lefts if topic == self._left else rights).append(image)
            while lefts and rights:
                (tl, left), (tr, right) = lefts[0], rights[0]
                skew = float(np.median(skews)) if skews else tr - tl
                if abs(tr - tl - skew) >= 0.5 * period:
                    (lefts if tl + skew < tr else rights).popleft()
                    continue
                lefts.popleft()
                rights.popleft()
                skews.append(tr - tl)
                if tl > last_left:
                    period = min(period, tl - last_left)
                last_left = tl
                sequence += 1
                yield RecordedFrame(StereoFrame(left, right, tl, tr, sequence), self.joints_at(tl))

    def _peek(self) -> RecordedFrame | None:
        if not self._ahead:
            nxt = next(self._frames, None)
            if nxt is None:
                return None
            self._ahead.append(nxt)
        return self._ahead[0]

    def frames(self) -> Iterator[RecordedFrame]:
        """The frames not yet grabbed, in order (the timeline's head does not move)."""
        while (nxt := self._peek()) is not None:
            self._ahead.popleft()
            yield nxt

    def grab(self) -> StereoFrame:
        if self._peek() is None:
            raise ReplayEnded(f"the recording {self.path} has no more frames (after "
                              f"{self.grabbed})")
        self.current = self._ahead.popleft()
        self.grabbed += 1
        self.moved = False
        return self.current.frame

    def pose(self) -> tuple[float, dict[str, float]]:
        """(time, joints) of the head now: the last frame's; after a move (or before the
        first frame), the next frame's, just before its exposure."""
        if self.moved or self.current is None:
            nxt = self._peek()
            if nxt is not None:
                return nxt.frame.t_left - BEFORE_S, nxt.joints
        if self.current is None:
            raise ReplayEnded(f"the recording {self.path} has no frames")
        return self.current.frame.t_left, self.current.joints


class ReplayClock:
    """The bag's time: the replayed head's; a sleep passes none of it."""

    def __init__(self, timeline: ReplayTimeline) -> None:
        self.timeline = timeline

    def monotonic(self) -> float:
        return self.timeline.pose()[0]

    def sleep(self, seconds: float) -> None:
        if not math.isfinite(seconds):
            raise ValueError(f"sleep {seconds}")


class ReplayController(MotionController):
    """The recorded joints, read-only: every axis homed, enabled and in position."""

    backend_name = "replay"

    def __init__(self, model: HeadModel, *, bag: str, clock: Any = None,
                 **options: Any) -> None:
        # ``clock`` is the caller's, for other backends: a replay runs on the bag's time.
        self.timeline = ReplayTimeline(bag)
        super().__init__(model, clock=ReplayClock(self.timeline), **options)

    def _open_device(self) -> ControllerInfo:
        return ControllerInfo(backend="replay", model="a recording", version="1",
                              extra={"bag": str(self.timeline.path)})

    def _close_device(self) -> None:
        pass

    def _read_states(self) -> dict[str, AxisState]:
        _, joints = self.timeline.pose()
        missing = [name for name in self.model.axes if name not in joints]
        if missing:
            raise BagError(f"{self.timeline.path}: the recorded joints have no "
                           f"{', '.join(missing)} (a head of other axes than the config's)")
        return {name: AxisState(joints[name], 0.0, True, True, True) for name in self.model.axes}

    def _move_absolute(self, targets: dict[AxisSpec, float]) -> None:
        self.timeline.moved = True

    def _set_speeds(self, speeds: dict[AxisSpec, float]) -> None:
        pass

    def _set_accelerations(self, accels: dict[AxisSpec, float]) -> None:
        pass

    def _home_axes(self, axes: list[AxisSpec]) -> None:
        pass

    def _stop_axes(self, axes: list[AxisSpec]) -> None:
        pass

    def _kill_axes(self, axes: list[AxisSpec]) -> None:
        pass


class ReplayStereoCamera(StereoCamera):
    """The recorded frames, in order."""

    backend_name = "replay"
    paced = True

    def __init__(self, timeline: ReplayTimeline) -> None:
        self.timeline = timeline

    def open(self) -> None:
        pass

    def grab(self) -> StereoFrame:
        return self.timeline.grab()

    def close(self) -> None:
        pass
