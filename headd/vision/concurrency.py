"""Process-wide machinery of the dense map: a helper thread for the second core, OpenCV
single-threaded while maps run, and both made whole again in a forked child.

OpenCV and numpy let go of the GIL inside their calls, so a second Python thread runs
them on the second core: ``on_helper`` hands it a piece of work (what the dense map
gives it is in ``headd.vision.dense``).
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager
from typing import TypeVar

import cv2

_R = TypeVar("_R")

_helper_lock = threading.Lock()
_helper: ThreadPoolExecutor | None = None
_on_this_thread = threading.local()

_serial_lock = threading.Lock()
_serial_users = 0
_saved_threads = 0
_forked = False                 # this process is a forked child (``_after_fork_in_child``)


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
    if _serial_users:
        _serial_users = 0
        cv2.setNumThreads(_saved_threads)
    _forked = True


os.register_at_fork(after_in_child=_after_fork_in_child)
