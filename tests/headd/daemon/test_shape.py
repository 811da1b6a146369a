"""The daemon package's shape, from its source: rooms of one concern each, the parts never
importing the core back, no mixins, and one way to change the mode."""

from __future__ import annotations

import ast
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[3]
PACKAGE = ROOT / "headd" / "daemon"
MAX_CLASS_LINES = 250
MAX_FUNCTION_LINES = 60


def parsed(folder: pathlib.Path) -> dict[str, ast.Module]:
    return {str(p.relative_to(ROOT)): ast.parse(p.read_text())
            for p in sorted(folder.rglob("*.py"))}


def lines_of(node: ast.AST) -> int:
    start = min([node.lineno] + [d.lineno for d in getattr(node, "decorator_list", [])])
    return node.end_lineno - start + 1


def oversized(trees: dict[str, ast.Module]) -> list[str]:
    found = []
    for path, tree in trees.items():
        for node in ast.walk(tree):
            limit = (MAX_CLASS_LINES if isinstance(node, ast.ClassDef) else MAX_FUNCTION_LINES
                     if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) else None)
            if limit is not None and lines_of(node) > limit:
                found.append(f"{path}:{node.name} ({lines_of(node)} lines)")
    return found


def mode_assignments(trees: dict[str, ast.Module]) -> list[str]:
    """Where an attribute ``_mode`` is assigned, as path:function, but for the one setter
    (and the initial value)."""
    found = []
    for path, tree in trees.items():
        for func in ast.walk(tree):
            if not isinstance(func, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(func):
                targets = (node.targets if isinstance(node, ast.Assign) else [node.target]
                           if isinstance(node, (ast.AugAssign, ast.AnnAssign)) else [])
                for target in targets:
                    for t in ast.walk(target):
                        if isinstance(t, ast.Attribute) and t.attr == "_mode":
                            found.append(f"{path}:{func.name}")
    return [f for f in found if not f.endswith(("state.py:__init__", "state.py:set_mode"))]


def imports_of(tree: ast.Module) -> list[str]:
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.append(node.module)
    return names


def test_no_class_over_250_lines_and_no_function_over_60():
    assert oversized(parsed(PACKAGE)) == []


def test_the_parts_never_import_the_core():
    offenders = {path: [m for m in imports_of(tree) if m in ("headd.daemon", "headd.daemon.core")]
                 for path, tree in parsed(PACKAGE).items()
                 if not path.endswith(("core.py", "__init__.py"))}
    assert {path: found for path, found in offenders.items() if found} == {}


def test_no_class_of_the_package_derives_from_another_of_it():
    trees = parsed(PACKAGE)
    ours = {node.name for tree in trees.values() for node in ast.walk(tree)
            if isinstance(node, ast.ClassDef)}
    derived = [f"{node.name}({base.id})" for tree in trees.values() for node in ast.walk(tree)
               if isinstance(node, ast.ClassDef)
               for base in node.bases if isinstance(base, ast.Name) and base.id in ours]
    assert derived == []


def test_the_mode_is_changed_only_by_its_setter():
    """Anywhere in headd: a mode set past the setter is not announced (STATUS=)."""
    assert mode_assignments(parsed(ROOT / "headd")) == []


def test_the_checks_catch_what_they_are_for():
    bypass = ast.parse("class Daemon:\n    def _recover(self):\n        self._mode = 'fault'\n")
    assert mode_assignments({"headd/daemon.py": bypass}) == ["headd/daemon.py:_recover"]
    setter = ast.parse("class DaemonState:\n"
                       "    def set_mode(self, mode):\n        self._mode = mode\n")
    assert mode_assignments({"headd/daemon/state.py": setter}) == []
    long = ast.parse("def f():\n" + "    x = 1\n" * 60)
    assert oversized({"x.py": long}) == ["x.py:f (61 lines)"]
