"""The controller's turns (headd.drivers.turns, issue 28 defect 1): a stop waiting for
the line has it next, before callers that asked earlier."""

from __future__ import annotations

import threading

import pytest

from headd.drivers.errors import LimitError
from headd.drivers.trc import TrcController
from headd.drivers.turns import Turns


def test_a_first_turn_goes_before_callers_that_waited_longer():
    turns = Turns()
    order: list[str] = []
    turns.acquire()                      # the control thread, in a transaction
    started = threading.Barrier(2, timeout=5)

    def ordinary(name: str) -> None:
        started.wait()
        with turns:
            order.append(name)

    def stop() -> None:
        with turns.first():
            order.append("stop")

    waiting = [threading.Thread(target=ordinary, args=("read",))]
    waiting[0].start()
    started.wait()
    threading.Event().wait(0.05)         # the read is waiting for the line
    waiting.append(threading.Thread(target=stop))
    waiting[1].start()
    for _ in range(1000):                # the stop is waiting too (however loaded the machine)
        if turns._first_waiting:
            break
        threading.Event().wait(0.005)
    assert turns._first_waiting == 1 and order == []
    turns.release()
    for thread in waiting:
        thread.join(5)
    assert order == ["stop", "read"]


def test_turns_are_reentrant_and_only_their_holder_releases_them():
    turns = Turns()
    with turns, turns.first(), turns:
        pass
    with pytest.raises(RuntimeError, match="not held by this thread"):
        turns.release()


def test_a_move_whose_check_raises_sends_nothing(homed_trc: TrcController, pmac_server):
    """A job's move after a stop that came first: not sent (the stop is not undone)."""
    count = pmac_server.line_count

    def stopped() -> None:
        raise LimitError("stopped")

    with pytest.raises(LimitError, match="stopped"):
        homed_trc.move({"pan": 10.0}, check=stopped)
    assert pmac_server.line_count == count
    homed_trc.move({"pan": 1.0}, check=lambda: None)
    assert pmac_server.line_count == count + 1


def test_a_first_turn_not_had_in_time_says_so_and_holds_nobody_back():
    turns = Turns()
    turns.acquire()
    had: list[bool] = []

    def stop() -> None:
        with turns.first(timeout_s=0.05) as got:
            had.append(got)

    thread = threading.Thread(target=stop)
    thread.start()
    thread.join(5)
    assert had == [False]
    turns.release()
    other = threading.Thread(target=lambda: turns.acquire() and turns.release())
    other.start()
    other.join(5)
    assert not other.is_alive()             # the one that gave up waits for nothing
