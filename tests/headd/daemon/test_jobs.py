"""Jobs taking over from each other (``supersede``), on the daemon's shared state with the
simulated controller and a real notify socket: the older job ends without a stop and the
daemon is never idle in between; what ends the older job with a failure or a stop keeps
the newer one from starting."""

from __future__ import annotations

import threading
from collections.abc import Iterator

import pytest

from headd.bus.messages import CommandError
from headd.config import parse_config
from headd.control.loop import check_cancel
from headd.daemon.jobs import Jobs, Replan
from headd.daemon.mode import Mode
from headd.daemon.recovery import Recovery
from headd.daemon.state import DaemonState
from headd.drivers.errors import FaultError, HeadTimeoutError
from headd.sim.backend import SimController
from headd.systemd import Notifier
from tests.headd.daemon.test_state import manager_socket, received


@pytest.fixture
def jobs(tmp_path) -> Iterator[tuple[Jobs, DaemonState, object]]:
    """The jobs, their state (its STATUS= lines to a socket) and the socket."""
    address = str(tmp_path / "notify")
    with manager_socket(address) as sock:
        config = parse_config({})
        state = DaemonState(config, Notifier(address))
        motion = SimController(config.model)
        motion.open()
        motion.activate()
        motion.home()
        motion.wait_homed(timeout_s=10)
        state.motion = motion
        yield Jobs(state, new_job=lambda: None, announce_map=lambda *a, **k: None), state, sock
        motion.close()


def control_thread(jobs: Jobs, count: int) -> threading.Thread:
    """The control thread's part: run the next ``count`` jobs."""
    def run() -> None:
        for _ in range(count):
            job = jobs.next(timeout_s=5)
            assert job is not None
            jobs.run(job)
    thread = threading.Thread(target=run)
    thread.start()
    return thread


def test_a_job_taken_over_ends_without_a_stop_and_the_daemon_stays_busy(jobs):
    jobs, state, sock = jobs
    motion = state.motion
    pan = motion.head.by_name["pan"]
    motion.set_speed({"pan": 9.0})
    started = threading.Event()
    seen: dict = {}

    def first() -> None:
        motion.move({"pan": 30.0})
        started.set()
        while True:
            jobs.check_superseded()
            motion.read_state()

    def second() -> None:
        # Still on its way to the first job's target: nothing stopped it.
        seen["target_counts"] = pan.target
        seen["mode"], seen["current"] = state.mode, state.current
        motion.stop()

    thread = control_thread(jobs, 2)
    one = jobs.submit("move", first, supersede=True)
    assert started.wait(timeout=5)
    received(sock)                                   # the first job's STATUS= lines
    two = jobs.submit("move", second, supersede=True, planned_from=one)
    thread.join(timeout=10)
    with pytest.raises(CommandError, match=f"move: superseded by move job {two.id}"):
        one.future.result(timeout=1)
    assert seen == {"target_counts": pytest.approx(30.0 * 200), "mode": Mode.MOVING,
                    "current": two}
    # The mode went from moving to idle once, at the end of the second job.
    assert [line.split(":")[0] for line in received(sock)] == ["STATUS=idle"]
    assert state.current is None and state.mode is Mode.IDLE


def test_what_ends_a_job_with_a_failure_keeps_the_one_that_took_over_from_starting(jobs):
    jobs, state, _ = jobs
    started, taken_over = threading.Event(), threading.Event()
    ran: list[str] = []

    def first() -> None:
        started.set()
        assert taken_over.wait(timeout=5)
        raise FaultError("pan: fatal following error", axis="pan")

    thread = control_thread(jobs, 2)
    one = jobs.submit("move", first, supersede=True)
    assert started.wait(timeout=5)
    two = jobs.submit("move", lambda: ran.append("second"), supersede=True,
                      planned_from=one)
    taken_over.set()
    thread.join(timeout=10)
    with pytest.raises(CommandError, match="move: pan: fatal following error"):
        one.future.result(timeout=1)
    with pytest.raises(CommandError) as refused:
        two.future.result(timeout=1)
    assert str(refused.value) == (f"move: not started: move job {one.id}, which it took "
                                  "over from, failed: pan: fatal following error")
    assert ran == [] and state.current is None and state.mode is Mode.IDLE


def test_a_job_not_submitted_to_take_over_is_refused_as_busy(jobs):
    jobs, state, _ = jobs
    release = threading.Event()
    thread = control_thread(jobs, 1)
    running = jobs.submit("move", lambda: release.wait(timeout=5), supersede=True)
    try:
        with pytest.raises(CommandError, match=r"home: busy \(move\); send stop first"):
            jobs.submit("home", lambda: None)
        with pytest.raises(CommandError, match=r"move: busy \(move\)"):
            jobs.submit("move", lambda: None)          # without supersede
        assert state.current is running
    finally:
        release.set()
        thread.join(timeout=10)


def test_a_move_queued_to_take_over_is_not_started_after_a_fault(jobs):
    """A fault declared while the first move ran (and recovered from before the second
    could start) keeps the queued one from starting: it was sent for a head that was."""
    jobs, state, _ = jobs
    started, faulted = threading.Event(), threading.Event()
    ran: list[str] = []

    def first() -> None:
        started.set()
        assert faulted.wait(timeout=5)

    thread = control_thread(jobs, 2)
    one = jobs.submit("move", first, supersede=True)
    assert started.wait(timeout=5)
    two = jobs.submit("move", lambda: ran.append("second"), supersede=True,
                      planned_from=one)
    state.recovery_stats.link_faults += 1          # what a recovery counts as it begins
    faulted.set()
    thread.join(timeout=10)
    assert not thread.is_alive()
    with pytest.raises(CommandError, match="move: not started: a fault came after it was "
                       "sent"):
        two.future.result(timeout=1)
    assert ran == [] and state.current is None


def test_a_stop_in_progress_is_not_taken_over_from_and_a_stale_plan_is_replanned(jobs):
    jobs, state, _ = jobs
    release = threading.Event()
    thread = control_thread(jobs, 1)
    running = jobs.submit("move", lambda: release.wait(timeout=5), supersede=True)
    try:
        with pytest.raises(Replan):          # planned as if nothing ran
            jobs.submit("move", lambda: None, supersede=True, planned_from=None)
        state.cancel.set()                   # a stop, not yet seen by the running move
        with pytest.raises(CommandError, match=rf"move: a stop is in progress \(move job "
                           rf"{running.id} is ending\)"):
            jobs.submit("move", lambda: None, supersede=True, planned_from=running)
        assert state.cancel.is_set() and state.current is running   # the stop kept
    finally:
        release.set()
        thread.join(timeout=10)


def test_a_stop_keeps_the_move_that_took_over_from_starting_after_a_recovery_clears_it(jobs):
    """A stop whose send meets a link error is kept pending only once its send has given
    up; a recovery that begins between the stopped move and the one queued to take over
    from it (another read met the same error) clears the stop's cancel first. What ended
    the older move (the stop) must still end the newer one: no axis moves after the stop."""
    jobs, state, _ = jobs
    motion = state.motion
    pan = motion.head.by_name["pan"]
    recovery = Recovery(state, parse_config({}).daemon, lambda: None)
    started = threading.Event()

    def first() -> None:
        motion.set_speed({"pan": 9.0})
        motion.move({"pan": 40.0})
        started.set()
        motion.wait_in_position(["pan"], timeout_s=10, check=lambda: check_cancel(state.cancel))

    def control() -> None:
        """The control thread's loop (Daemon._serve): a job, a recovery if needed, a job."""
        for _ in range(2):
            if recovery.needed():
                recovery.recover()
            job = jobs.next(timeout_s=5)
            assert job is not None
            jobs.run(job)

    thread = threading.Thread(target=control)
    thread.start()
    one = jobs.submit("move", first, supersede=True)
    assert started.wait(timeout=5)
    two = jobs.submit("move", lambda: motion.move({"pan": -40.0}), supersede=True,
                      planned_from=one)
    state.suspect(HeadTimeoutError("no reply within 0.2 s"))   # a state read's error
    state.cancel.set()                               # the stop: its send still under way
    thread.join(timeout=10)
    assert not thread.is_alive()
    with pytest.raises(CommandError, match=rf"^move: not started: move job {one.id}, which "
                       "it took over from, stopped"):
        two.future.result(timeout=1)
    assert state.recovery_stats.transient_errors == 1     # the recovery did run between
    motion.head.update()
    assert pan.target >= 0.0, "pan was sent towards -40 after the stop"
