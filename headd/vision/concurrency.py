"""Process-wide machinery of the dense map: a helper thread for the second core, OpenCV
single-threaded while maps run, and both made whole again in a forked child.

OpenCV and numpy let go of the GIL inside their calls, so a second Python thread runs
them on the second core: ``on_helper`` hands it a piece of work (what the dense map
gives it is in ``headd.vision.dense``). Whether that pays depends on whether the second
core is free: ``HelperChoice`` measures it. And glibc's malloc is told to keep the
memory the maps free (``keep_freed_memory``).
"""

from __future__ import annotations

import ctypes
import os
import statistics
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager
from typing import Generic, TypeVar

import cv2

_R = TypeVar("_R")

_helper_lock = threading.Lock()
_helper: ThreadPoolExecutor | None = None
_on_this_thread = threading.local()

_serial_lock = threading.Lock()
_serial_users = 0
_saved_threads = 0
_forked = False                 # this process is a forked child (``_after_fork_in_child``)
_memory_kept = False


def _mark_helper() -> None:
    _on_this_thread.is_helper = True


def _helper_thread() -> ThreadPoolExecutor:
    global _helper
    with _helper_lock:
        if _helper is None:
            _helper = ThreadPoolExecutor(max_workers=1, thread_name_prefix="headd-vision",
                                         initializer=_mark_helper)
        return _helper


def on_helper(fn: Callable[..., _R], *args: object) -> Future[_R]:
    """``fn(*args)`` on the helper thread, or on this one where the helper cannot take
    it: on the helper itself (it would wait for itself) and once the interpreter is
    shutting down (concurrent.futures then refuses new work, but a thread that has not
    ended yet may still make maps)."""
    if not getattr(_on_this_thread, "is_helper", False):
        try:
            return _helper_thread().submit(fn, *args)
        except RuntimeError:
            pass
    done: Future[_R] = Future()
    try:
        done.set_result(fn(*args))
    except Exception as exc:
        done.set_exception(exc)
    return done


class HelperJob(Generic[_R]):
    """``fn(*args)`` given to the helper thread (``on_helper``); whoever wants it first
    makes it: ``result`` takes the job back to this thread if the helper has not started
    it yet. On a busy machine the helper may not get a core for milliseconds, and the
    map waited for it: taken in turn in one process beside StereoBM (80 bench-pair maps
    each way, the process given a larger share of the 2 cores at load 22), maps with the
    helper took 10.1 ms waiting for its jobs and 7.2 taking them back (6.4-6.7 on one
    thread); at the process's plain share, 34.8 and 26.8 ms (one thread 28.6-33.0)."""

    def __init__(self, fn: Callable[..., _R], *args: object) -> None:
        self._fn, self._args = fn, args
        self._future = on_helper(fn, *args)

    def result(self) -> _R:
        """The job's result (asked for once), made here if the helper has not started it."""
        if self._future.cancel():
            return self._fn(*self._args)
        return self._future.result()

    def cancel(self) -> None:
        """Not wanted: the helper does not start it (one it has started runs on)."""
        self._future.cancel()


# glibc's mallopt: both thresholds fixed at the values its own dynamic rule reaches at
# its cap (under 32 MiB from the heap, up to twice that kept free at the heap's top).
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_MMAP_THRESHOLD_BYTES = 32 << 20
_TRIM_THRESHOLD_BYTES = 2 * _MMAP_THRESHOLD_BYTES


def keep_freed_memory() -> None:
    """Have glibc keep the memory a map frees for the next one, once per process.

    With its thresholds left to its dynamic rule, glibc gave memory back to the system
    after maps and the next map faulted it in again: on the pairs of a recorded
    exploration (``headd bench vision --replay``) 1700 page faults a 512x480 map, its CPU
    time 17 ms instead of 11 on the loaded machine it was measured on (resource.getrusage;
    MALLOC_TRIM_THRESHOLD_ alone left 744 faults, MALLOC_MMAP_THRESHOLD_ alone 2548, both
    1). The process then keeps up to 64 MiB of freed memory. Only with glibc (elsewhere
    nothing is changed)."""
    global _memory_kept
    if _memory_kept:
        return
    _memory_kept = True
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None)
    except OSError:
        return
    # gnu_get_libc_version is glibc's own: another libc's mallopt options differ.
    if not hasattr(libc, "gnu_get_libc_version") or not hasattr(libc, "mallopt"):
        return
    libc.mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    libc.mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_BYTES)
    libc.mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD_BYTES)


class HelperChoice:
    """Whether the dense map's pieces of work for the helper thread pay, measured on the
    maps themselves: the median time per pixel of the last ``KEPT`` maps made with the
    helper and of the last ones made without, each way tried in turn at first and then
    on every ``TRY_EVERY``-th map, the faster way taken otherwise. Both ways make the
    same map bit for bit; only the time differs. (On 2 cores the helper saved ~10 % of
    a 512x480 map with the second core free, and cost 8-12 % on a loaded machine, where
    each hand-over of the GIL between the two threads waits for the scheduler:
    docs/vision.md, "Its time".)"""

    KEPT = 15
    TRY_EVERY = 8

    def __init__(self) -> None:
        self._reset()

    def _reset(self) -> None:
        self._lock = threading.Lock()
        self._times: dict[bool, deque[float]] = {way: deque(maxlen=self.KEPT)
                                                 for way in (True, False)}
        self._maps = 0
        self.taken = {True: 0, False: 0}    # maps made each way (timed), for reports

    def helper_pays(self) -> bool:
        """Whether the next map should use the helper."""
        with self._lock:
            self._maps += 1
            for helped in (True, False):
                if len(self._times[helped]) < self.KEPT // 2:
                    return helped
            faster = statistics.median(self._times[True]) <= statistics.median(
                self._times[False])
            return faster if self._maps % self.TRY_EVERY else not faster

    def after_fork(self) -> None:
        """In a forked child: the lock free (another thread may have held it in the
        fork), and its times measured afresh (the child's machine share is its own)."""
        self._reset()

    @contextmanager
    def timed(self, helped: bool, pixels: int) -> Iterator[None]:
        """Measures the map made inside, and records it for ``helped`` (a failed map
        measures nothing)."""
        start = time.perf_counter()
        yield
        self.record(helped, time.perf_counter() - start, pixels)

    def record(self, helped: bool, seconds: float, pixels: int) -> None:
        """A map made in ``seconds`` with the helper or without."""
        with self._lock:
            self._times[helped].append(seconds / max(pixels, 1))
            self.taken[helped] += 1


HELPER_CHOICE = HelperChoice()


@contextmanager
def opencv_serial() -> Iterator[None]:
    """OpenCV single-threaded inside the block, its own setting restored when the last
    block in flight (on any thread) ends. The dense map makes ~300 OpenCV calls, most
    on small images; waking OpenCV's thread pool for each costs more than the second
    core gains (measured on 2 cores: 2.5 ms of system time a map, the map 9 % slower).
    OpenCV calls on other threads meanwhile run single-threaded too: slower, not wrong.
    In a forked child, OpenCV's setting stays as it is (``_after_fork_in_child``)."""
    global _serial_users, _saved_threads
    if _forked:
        yield
        return
    with _serial_lock:
        if _serial_users == 0:
            _saved_threads = cv2.getNumThreads()
            cv2.setNumThreads(1)
        _serial_users += 1
    try:
        yield
    finally:
        with _serial_lock:
            _serial_users -= 1
            if _serial_users == 0:
                cv2.setNumThreads(_saved_threads)


def _after_fork_in_child() -> None:
    # A forked child has the executor but not its thread: work given to it would wait
    # forever; it makes its own helper when it needs one. Nor has it the threads that
    # were inside opencv_serial(): OpenCV gets its own setting back (its pool was
    # stopped at one thread, so that is safe), and the locks start free (a fork while
    # another thread held one would leave it held for good). After that the child
    # does not change OpenCV's setting: cv2.setNumThreads in a child forked while the
    # parent's OpenCV pool had threads waits for good on that pool's condition
    # variable, copied with waiters that are not in the child (a ProcessPoolExecutor
    # worker of the linear-unit experiment hung so once its vergence loop made maps).
    global _helper, _helper_lock, _serial_lock, _serial_users, _forked
    _helper = None
    _helper_lock = threading.Lock()
    _serial_lock = threading.Lock()
    HELPER_CHOICE.after_fork()
    if _serial_users:
        _serial_users = 0
        cv2.setNumThreads(_saved_threads)
    _forked = True


os.register_at_fork(after_in_child=_after_fork_in_child)
