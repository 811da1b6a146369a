"""The order of the daemon's commands (headd.bus.dispatch, issue 28 defect 1): a bound on
those of a kind in flight, refused beyond it with the reason; a stop refuses what is
queued, and, in a flood, what keeps coming until it pauses."""

from __future__ import annotations

import threading
from collections.abc import Iterator

import pytest

from headd.bus.dispatch import Dispatcher, Queued
from headd.bus.messages import CommandError


class Clock:
    """A clock the test moves."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def clock() -> Clock:
    return Clock()


@pytest.fixture
def dispatcher(clock: Clock) -> Iterator[Dispatcher]:
    d = Dispatcher(max_in_flight=3, quiet_s=0.25, clock=clock, turn_wait_s=30.0)
    yield d
    d.close()


def command(d: Dispatcher, name: str, answers: list[str],
            hold: threading.Event | None = None) -> Queued:
    """A command admitted and queued: running it notes "ran" (after ``hold``, if given),
    refusing it notes the reason; either way it is answered."""
    def run() -> None:
        if hold is not None:
            hold.wait(10)
        answers.append("ran")
        d.release(name)

    def refuse(reason: str) -> None:
        answers.append(reason)
        d.release(name)

    queued = Queued(name, run, refuse)
    d.put(queued)                                    # admitted and queued at once
    return queued


def wait_for(predicate, what: str) -> None:
    done = threading.Event()
    for _ in range(1000):
        if predicate():
            return
        done.wait(0.01)
    raise AssertionError(what)


def test_beyond_the_bound_in_flight_a_command_is_refused_with_the_reason(dispatcher):
    hold = threading.Event()
    answers: list[str] = []
    command(dispatcher, "move", answers, hold)      # running, held
    command(dispatcher, "move", answers)
    command(dispatcher, "move", answers)
    with pytest.raises(CommandError, match=r"^move: refused: 3 move commands are in flight, "
                       r"the most the daemon takes; wait for their replies$"):
        dispatcher.admit("move")
    dispatcher.admit("home")                        # a bound of its own kind
    dispatcher.release("home")
    hold.set()
    wait_for(lambda: answers == ["ran"] * 3, "the three moves ran in turn")
    assert dispatcher.in_flight("move") == 0
    command(dispatcher, "move", answers)            # room again
    wait_for(lambda: len(answers) == 4, "the fourth ran")


def test_a_stop_refuses_what_is_queued_and_waits_for_the_command_being_dispatched(
        dispatcher):
    hold = threading.Event()
    answers: list[str] = []
    command(dispatcher, "move", answers, hold)
    wait_for(lambda: dispatcher.in_flight("move") == 1 and not dispatcher._queue,
             "the first move taken by the dispatcher's thread")
    command(dispatcher, "move", answers)
    command(dispatcher, "fixate", answers)
    inside: list[str] = []

    def stop() -> None:
        with dispatcher.stopping() as stop:
            inside.append(f"stop, {stop.queued} taken out, after {list(answers)}")

    stopper = threading.Thread(target=stop)
    stopper.start()
    stopper.join(0.2)
    assert stopper.is_alive() and not inside         # the move being dispatched first
    hold.set()
    stopper.join(5)
    assert inside == ["stop, 2 taken out, after ['ran']"]
    assert answers == ["ran", "move: not run: a stop came after it reached the daemon",
                       "fixate: not run: a stop came after it reached the daemon"]
    assert dispatcher.in_flight("move") == dispatcher.in_flight("fixate") == 0


def test_after_a_stop_in_a_flood_commands_are_refused_until_they_pause(dispatcher, clock):
    hold = threading.Event()
    answers: list[str] = []
    for _ in range(3):
        command(dispatcher, "move", answers, hold)
    with pytest.raises(CommandError, match="in flight"):
        dispatcher.admit("move")                     # the bound is full: a flood
    with dispatcher.stopping() as stop:
        assert stop.queued >= 2
    hold.set()
    wait_for(lambda: dispatcher.in_flight("move") == 0, "the moves answered")
    for _ in range(5):                               # still coming, 10 ms apart
        clock.now += 0.01
        with pytest.raises(CommandError, match=r"^home: refused: a stop came in a flood of "
                           r"commands, which goes on \(the last 10\.0 ms before this one\); "
                           r"send it again once none has been sent for 0\.25 s$"):
            dispatcher.admit("home")
    with pytest.raises(CommandError, match="a stop came in a flood"):
        command(dispatcher, "move", answers)         # put admits: refused, not queued
    assert not dispatcher._queue and dispatcher.in_flight("move") == 0
    clock.now += 0.26                                # a pause: what comes now is new
    dispatcher.admit("move")
    dispatcher.release("move")
    clock.now += 0.001
    dispatcher.admit("move")                         # and the fence is gone
    dispatcher.release("move")


def test_a_stop_without_a_flood_refuses_nothing_after_it(dispatcher, clock):
    """A client that sends one command at a time: a move right after its stop is taken."""
    answers: list[str] = []
    command(dispatcher, "move", answers)
    wait_for(lambda: answers == ["ran"], "the move ran")
    clock.now += 0.001
    with dispatcher.stopping() as stop:
        assert stop.queued == 0
    clock.now += 0.001
    dispatcher.admit("move")
    dispatcher.release("move")


def test_a_stop_goes_ahead_of_a_command_that_hangs_being_dispatched(clock):
    d = Dispatcher(max_in_flight=3, quiet_s=0.25, clock=clock, turn_wait_s=0.05)
    hold = threading.Event()
    answers: list[str] = []
    try:
        command(d, "move", answers, hold)            # a handler that never returns
        wait_for(lambda: not d._queue, "the move taken by the dispatcher's thread")
        command(d, "home", answers)
        with d.stopping() as stop:
            assert stop.queued == 1
        assert answers == ["home: not run: a stop came after it reached the daemon"]
    finally:
        hold.set()
        d.close()


def test_a_stop_that_stops_nothing_leaves_what_is_queued_to_run(clock):
    """A stop of a job that is not the daemon's (kept): the queue runs on, in its order,
    and no fence, though the bound was full."""
    d = Dispatcher(max_in_flight=3, quiet_s=0.25, clock=clock, turn_wait_s=0.05)
    hold = threading.Event()
    answers: list[str] = []
    try:
        command(d, "move", answers, hold)            # being run, held
        wait_for(lambda: not d._queue, "the first move taken by the dispatcher's thread")
        command(d, "move", answers)
        command(d, "move", answers)
        with pytest.raises(CommandError, match="in flight"):
            d.admit("move")                          # a flood
        with d.stopping() as stop:
            assert stop.queued == 2
            stop.keep()
        assert len(d._queue) == 2
        clock.now += 0.001
        d.admit("fixate")                            # not fenced
        d.release("fixate")
        hold.set()
        wait_for(lambda: answers == ["ran"] * 3, "all three ran")
    finally:
        hold.set()
        d.close()


def test_a_stop_of_another_job_over_the_bus_refuses_nothing_queued():
    """``cmd/stop {"job": N}`` for a job not the daemon's stops nothing, so it refuses
    nothing either: on a real Zenoh session, the move queued behind the one being run is
    run, not answered ``not run``."""
    from headd.bus import Bus, BusSettings, Client
    from tests.conftest import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    bus = Bus("disp", BusSettings(listen=(endpoint,)))
    hold = threading.Event()
    ran: list[int] = []

    def move(payload: dict) -> dict:
        if not ran:
            hold.wait(10)                           # the first holds the dispatcher
        ran.append(payload["axes"]["pan"])
        return {"ran": payload["axes"]["pan"]}

    def stop(payload: dict) -> dict:
        return {"stopped": "job" not in payload}

    bus.open()
    client = Client("disp", endpoint)
    replies: dict[int, object] = {}

    def send(pan: int) -> None:
        try:
            replies[pan] = client.call("move", {"axes": {"pan": pan}}, timeout_s=20)
        except CommandError as err:
            replies[pan] = str(err)

    try:
        bus.serve({"move": move, "stop": stop})
        senders = [threading.Thread(target=send, args=(1,))]
        senders[0].start()
        wait_for(lambda: bus.dispatcher.in_flight("move") == 1 and not bus.dispatcher._queue,
                 "the first move being run")
        senders.append(threading.Thread(target=send, args=(2,)))
        senders[1].start()
        wait_for(lambda: len(bus.dispatcher._queue) == 1, "the second move queued")
        assert client.call("stop", {"job": 99}, timeout_s=10)["stopped"] is False
        # Given back (the stop's reply is sent before): queued again, not answered.
        wait_for(lambda: len(bus.dispatcher._queue) == 1, "the second move queued again")
        assert 2 not in replies
        hold.set()
        for sender in senders:
            sender.join(30)
        assert ran == [1, 2]
        assert {pan: reply["ran"] for pan, reply in replies.items()} == {1: 1, 2: 2}, replies
    finally:
        hold.set()
        client.close()
        bus.close()
