"""A name means one thing: in headd.vision a parameter keeps the type it is declared with
for the whole call (``center_disparity`` once rebound its int ``window`` to a
PhaseParams half-way through)."""

from __future__ import annotations

import inspect
import sys
import types
import typing
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np

from headd.vision import (
    center_disparity,
    confidence_energy,
    confidence_map,
    correlation_shift,
    disparity_map,
    level_maps,
    patch_similarity,
)
from headd.vision.synthetic import shifted_pair, to_uint8


def _kinds(hint: object) -> tuple[type, ...] | None:
    """The classes a value declared ``hint`` may be of; None where that is not checked
    here (Literal, TypeVar, ...)."""
    if hint is float:
        return (float, int)              # an int is a float, as for type checkers
    if isinstance(hint, type):
        return (hint,)
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        parts = [_kinds(arg) for arg in typing.get_args(hint)]
        if any(part is None for part in parts):
            return None
        return tuple(kind for part in parts if part for kind in part)
    if isinstance(origin, type):
        return (origin,)                 # tuple[...], Future[...]: the container
    return None


def _function(code: types.CodeType, module: str) -> Callable[..., object] | None:
    """The function of headd.vision whose code ``code`` is (None for nested ones)."""
    obj: object = sys.modules.get(module)
    for part in code.co_qualname.split("."):
        if obj is None or part == "<locals>":
            return None
        obj = inspect.getattr_static(obj, part, None)
        if isinstance(obj, (classmethod, staticmethod)):
            obj = obj.__func__
        elif isinstance(obj, property):
            obj = obj.fget
    if not callable(obj):
        return None
    obj = inspect.unwrap(obj)           # lru_cache, contextmanager
    return obj if getattr(obj, "__code__", None) is code else None


def _declared(code: types.CodeType, module: str) -> dict[str, tuple[type, ...]]:
    fn = _function(code, module)
    if fn is None:
        return {}
    hints = typing.get_type_hints(fn)
    named = code.co_varnames[:code.co_argcount + code.co_kwonlyargcount]
    return {name: kinds for name in named if name in hints
            for kinds in [_kinds(hints[name])] if kinds is not None}


@contextmanager
def _parameters_watched(problems: dict[str, str]) -> Iterator[dict[str, int]]:
    """Record in ``problems`` every parameter of a headd.vision function (called on this
    thread) that comes to hold a value of another type than declared, and where; yield
    how many times each function was seen."""
    seen: dict[str, int] = {}
    declared: dict[types.CodeType, dict[str, tuple[type, ...]]] = {}

    def on_call(frame: types.FrameType, event: str, arg: object) -> object:
        module = frame.f_globals.get("__name__", "")
        if event != "call" or not module.startswith("headd.vision"):
            return None
        code = frame.f_code
        if code not in declared:
            declared[code] = _declared(code, module)
        checked = declared[code]
        if not checked:
            return None
        seen[code.co_qualname] = seen.get(code.co_qualname, 0) + 1

        def on_line(frame: types.FrameType, event: str, arg: object) -> object:
            values = frame.f_locals
            for name, kinds in checked.items():
                if name in values and not isinstance(values[name], kinds):
                    problems.setdefault(
                        f"{module}.{code.co_qualname}: {name}",
                        f"holds a {type(values[name]).__name__} by line {frame.f_lineno}, "
                        f"declared {' | '.join(k.__name__ for k in kinds)}")
            return on_line

        return on_line

    before = sys.gettrace()
    sys.settrace(on_call)
    try:
        yield seen
    finally:
        sys.settrace(before)


def test_parameters_keep_their_declared_type_through_each_call():
    left, right = shifted_pair(2.6, (120, 128), seed=1)
    left8, right8 = to_uint8(left), to_uint8(right)
    problems: dict[str, str] = {}
    with _parameters_watched(problems) as seen:
        for level in range(3):
            for window in (1, 3, 7):
                center_disparity(left, right, level, window=window)
            confidence_energy(left8, right8, level)
        disparity_map(left, right)
        disparity_map(left8, right8, levels=2)
        level_maps(left, right, 0, 0.1)
        magnitude = np.abs(left - left.mean())
        confidence_map(magnitude, magnitude[:, ::-1].copy(), floor=1.0)
        correlation_shift(left, right, 1)
        patch_similarity(left, right)
    assert seen.get("center_disparity") == 9      # the watch did see the calls
    assert len(seen) >= 15
    assert not problems, "\n".join(f"{k} {v}" for k, v in sorted(problems.items()))
