"""ROS 2 names as headd takes them (``ros2.namespace``; :mod:`headd.ros2` names its
topics by the same rule): absolute, ``/``-separated tokens."""

from __future__ import annotations

import re

_NAME_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def name_problem(name: str) -> str | None:
    """Why ``name`` is no absolute ROS name (a namespace or topic), or None: ``/``-separated
    tokens of letters, digits and ``_``, none starting with a digit."""
    if name == "/":
        return None
    if not name.startswith("/"):
        return "it does not start with /"
    for token in name[1:].split("/"):
        if not _NAME_TOKEN.fullmatch(token):
            return (f"its part {token!r} is not letters, digits and _ (not starting with "
                    "a digit)" if token else "it has an empty part (// or a trailing /)")
    return None
